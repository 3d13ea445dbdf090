"""What the two programs' command lines share (`wpt`, wpt_service/cli, and `wpt-sim`,
sim_vehicle/cli.py): argument types with one set of rules for user numbers, the perturbation
flags, and the kernels' warm-up. Below both: it imports the core, wire and links only."""
