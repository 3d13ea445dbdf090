# Two hosts, the ground's side: the service alone, flying the case study through the vehicle
# host's router (docker/wpt-vehicle publishes its 7447).
#
#   WPT_VEHICLE_HOST=10.0.0.5 docker compose -f docker/wpt-ground/compose.yaml up --exit-code-from service
#   (Compose v1: docker-compose -f docker/wpt-ground/compose.yaml up --exit-code-from service)
#
# WPT_VEHICLE_HOST: the vehicle host's address; docker/zenoh/ground.json5 connects to it by
# the name vehicle-host.
x-hardened: &hardened  # read-only root, a tmpfs /tmp, no capabilities (docs/containers.md)
  image: ${WPT_IMAGE:-wpt:latest}
  read_only: true
  tmpfs: [/tmp]
  cap_drop: [ALL]
  security_opt: ["no-new-privileges:true"]

services:
  service:
    <<: *hardened
    command: ["wpt", "run", "--connect", "zenoh:1", "--zenoh-config", "/config/ground.json5",
              "--mission", "/missions/case_study.plan", "--log", "/logs/case_study.tlog",
              "--json", "/logs/case_study.json"]
    extra_hosts:
      - "vehicle-host:${WPT_VEHICLE_HOST:?set WPT_VEHICLE_HOST to the vehicle host's address}"
    volumes:
      - ../../missions:/missions:ro
      - ../zenoh:/config:ro
      - logs:/logs

volumes:
  logs:
