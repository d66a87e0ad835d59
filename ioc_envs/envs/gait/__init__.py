"""The gait-trainer plant of ``GaitSettings-v0`` (P3): body, orthosis, MuJoCo model, features, subjects, therapists."""
