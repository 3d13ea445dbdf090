# The stack over MAVLink/UDP: the simulated vehicle and the service flying the case study, the
# service reaching the vehicle by its service name. No Zenoh router: this path needs none.
#
#   make docker && docker compose -f docker/compose.udp.yaml up --exit-code-from service
x-image: &image
  image: ${WPT_IMAGE:-wpt:latest}

services:
  sim:
    <<: *image
    command: ["wpt-sim", "--mavlink", "0.0.0.0:14560", "--lockstep",
              "--start", "63.43955144321458,10.4", "--u0", "1.5",
              "--disturbance", "100,100,100,0,0,0"]

  service:
    <<: *image
    depends_on: [sim]
    command: ["wpt", "run", "--connect", "udpout:sim:14560", "--mission",
              "/missions/case_study.plan", "--log", "/logs/case_study.tlog",
              "--json", "/logs/case_study.json"]
    volumes:
      - ../missions:/missions:ro
      - logs:/logs

volumes:
  logs:
