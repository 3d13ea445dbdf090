# The stack over Eclipse Zenoh: a Zenoh router, the simulated vehicle and the service flying the
# case study through it.
#
#   make docker && docker compose -f docker/compose.yaml up --exit-code-from service
#
# MAVLink over UDP instead (no router): docker/compose.udp.yaml.
x-image: &image
  image: ${WPT_IMAGE:-wpt:latest}

services:
  router:
    <<: *image
    command: ["wpt", "router", "--zenoh-config", "/config/router.json5"]
    volumes:
      - ./zenoh:/config:ro

  sim:
    <<: *image
    depends_on: [router]
    command: ["wpt-sim", "--zenoh", "--vehicle-id", "1", "--zenoh-config", "/config/client.json5",
              "--lockstep", "--start", "63.43955144321458,10.4", "--u0", "1.5",
              "--disturbance", "100,100,100,0,0,0"]
    volumes:
      - ./zenoh:/config:ro

  service:
    <<: *image
    depends_on: [sim]
    command: ["wpt", "run", "--connect", "zenoh:1", "--zenoh-config", "/config/client.json5",
              "--mission", "/missions/case_study.plan", "--log", "/logs/case_study.tlog",
              "--json", "/logs/case_study.json"]
    volumes:
      - ../missions:/missions:ro
      - ./zenoh:/config:ro
      - logs:/logs

volumes:
  logs:
