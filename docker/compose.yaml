# The whole stack: a Zenoh router, the simulated vehicle and the service flying the case study.
#
#   make docker && docker compose -f docker/compose.yaml up --exit-code-from service
#
# TRANSPORT selects the path between service and vehicle: "zenoh" (through the router,
# default) or "udp" (MAVLink over UDP to the sim by its service name).
x-image: &image
  image: ${WPT_IMAGE:-wpt:latest}
  environment:
    TRANSPORT: ${TRANSPORT:-zenoh}

services:
  router:
    <<: *image
    command: ["wpt", "router", "--zenoh-config", "/config/router.json5"]
    volumes:
      - ./zenoh:/config:ro

  sim:
    <<: *image
    depends_on: [router]
    command:
      - sh
      - -c
      - >
        if [ "$$TRANSPORT" = udp ]; then
          exec wpt-sim --mavlink 0.0.0.0:14560 --lockstep --start 63.43955144321458,10.4 --u0 1.5 --disturbance 100,100,100,0,0,0;
        else
          exec wpt-sim --zenoh --vehicle-id 1 --zenoh-config /config/client.json5 --lockstep --start 63.43955144321458,10.4 --u0 1.5 --disturbance 100,100,100,0,0,0;
        fi
    volumes:
      - ./zenoh:/config:ro

  service:
    <<: *image
    depends_on: [sim]
    command:
      - sh
      - -c
      - >
        if [ "$$TRANSPORT" = udp ]; then
          exec wpt run --connect udpout:sim:14560 --mission /missions/case_study.plan --log /logs/case_study.tlog --json /logs/case_study.json;
        else
          exec wpt run --connect zenoh:1 --zenoh-config /config/client.json5 --mission /missions/case_study.plan --log /logs/case_study.tlog --json /logs/case_study.json;
        fi
    volumes:
      - ../missions:/missions:ro
      - ./zenoh:/config:ro
      - logs:/logs

volumes:
  logs:
