"""``ManipulationChain-v0`` (P1 §4): kinematics, dynamics (P1-16), the env and its synthetic subjects."""
