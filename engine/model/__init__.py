"""The musculoskeletal model: OpenSim tables, reference kinematics, MJCF generation, compiled model."""
