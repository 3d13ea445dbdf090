"""What a flight looks like in Foxglove: the channels of a flight (pose, mission scene,
controller, actuators, log) built from the service's and the simulator's state, served live
(Foxglove's WebSocket server) or recorded (MCAP), and any .tlog converted to MCAP.

The Foxglove SDK (`foxglove-sdk`) does the WebSocket protocol, MCAP and the schemas' encoding;
this package only decides what goes on which channel, when."""
