# Two hosts, the vehicle's side: the Zenoh router and the simulated vehicle. The router's 7447
# is published for the ground host's service (docker/wpt-ground), and the simulator serves a
# ground station (QGroundControl, MAVProxy) over MAVLink/UDP on a published 14551 while the
# service flies it over Zenoh.
#
#   WPT_PUBLISH_ADDRESS=10.0.0.5 docker compose -f docker/wpt-vehicle/compose.yaml up
#   (Compose v1: docker-compose -f docker/wpt-vehicle/compose.yaml up)
#
# WPT_PUBLISH_ADDRESS: this host's address the ground host reaches (0.0.0.0: every interface).
# Beyond a network you trust, use Zenoh's TLS and user/password (docs/security.md).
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
    ports:
      - "${WPT_PUBLISH_ADDRESS:?set WPT_PUBLISH_ADDRESS to the address the ground host reaches}:7447:7447"
    volumes:
      - ../zenoh:/config:ro

  sim:
    <<: *hardened
    depends_on: [router]
    command: ["wpt-sim", "--zenoh", "--vehicle-id", "1", "--zenoh-config", "/config/client.json5",
              "--gcs", "0.0.0.0:14551", "--lockstep", "--start", "63.43955144321458,10.4",
              "--u0", "1.5", "--disturbance", "100,100,100,0,0,0"]
    ports:
      - "${WPT_PUBLISH_ADDRESS:?set WPT_PUBLISH_ADDRESS}:14551:14551/udp"
    volumes:
      - ../zenoh:/config:ro
