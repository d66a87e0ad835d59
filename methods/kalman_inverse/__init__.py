"""Kalman-filter inverse learning of a personalised motion planner (P4): Variants I, II and III."""
