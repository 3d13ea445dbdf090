# The stack over MAVLink/UDP: the simulated vehicle and the service flying the case study, the
# service reaching the vehicle by its service name. No Zenoh router: this path needs none. Its
# own compose project (wpt-udp, this directory's name) and volume.
#
#   make docker && docker compose -f docker/wpt-udp/compose.yaml up --exit-code-from service
#   (Compose v1: docker-compose -f docker/wpt-udp/compose.yaml up --exit-code-from service)
x-hardened: &hardened  # read-only root, a tmpfs /tmp, no capabilities (docs/containers.md)
  image: ${WPT_IMAGE:-wpt:latest}
  read_only: true
  tmpfs: [/tmp]
  cap_drop: [ALL]
  security_opt: ["no-new-privileges:true"]

services:
  sim:
    <<: *hardened
    command: ["wpt-sim", "--mavlink", "0.0.0.0:14560", "--lockstep",
              "--start", "63.43955144321458,10.4", "--u0", "1.5",
              "--disturbance", "100,100,100,0,0,0"]

  service:
    <<: *hardened
    depends_on: [sim]
    command: ["wpt", "run", "--connect", "udpout:sim:14560", "--mission",
              "/missions/case_study.plan", "--log", "/logs/case_study.tlog",
              "--json", "/logs/case_study.json"]
    volumes:
      - ../../missions:/missions:ro
      - logs:/logs

volumes:
  logs:
