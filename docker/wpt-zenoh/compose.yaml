# The stack over Eclipse Zenoh: a Zenoh router, the simulated vehicle and the service flying the
# case study through it. Its own compose project (wpt-zenoh, this directory's name) and volume.
#
#   make docker && docker compose -f docker/wpt-zenoh/compose.yaml up --exit-code-from service
#   (Compose v1: docker-compose -f docker/wpt-zenoh/compose.yaml up --exit-code-from service)
#
# MAVLink over UDP instead (no router): docker/wpt-udp. Two hosts: docker/wpt-vehicle and
# docker/wpt-ground. The Compose Specification, read by Compose v2 and v1 (1.27+) alike.
x-hardened: &hardened  # read-only root, a tmpfs /tmp, no capabilities (docs/containers.md)
  image: ${WPT_IMAGE:-wpt:latest}
  read_only: true
  tmpfs: [/tmp]
  cap_drop: [ALL]
  security_opt: ["no-new-privileges:true"]

services:
  router:
    <<: *hardened
    command: ["wpt", "router", "--zenoh-config", "/config/router.json5"]
    volumes:
      - ../zenoh:/config:ro

  sim:
    <<: *hardened
    depends_on: [router]
    command: ["wpt-sim", "--zenoh", "--vehicle-id", "1", "--zenoh-config", "/config/client.json5",
              "--lockstep", "--start", "63.43955144321458,10.4", "--u0", "1.5",
              "--disturbance", "100,100,100,0,0,0"]
    volumes:
      - ../zenoh:/config:ro

  service:
    <<: *hardened
    depends_on: [sim]
    command: ["wpt", "run", "--connect", "zenoh:1", "--zenoh-config", "/config/client.json5",
              "--mission", "/missions/case_study.plan", "--log", "/logs/case_study.tlog",
              "--json", "/logs/case_study.json"]
    volumes:
      - ../../missions:/missions:ro
      - ../zenoh:/config:ro
      - logs:/logs

volumes:
  logs:
