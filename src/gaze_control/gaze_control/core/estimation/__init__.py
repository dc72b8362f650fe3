"""Parameter estimation (section III: regression (7), (8), RLS) and state estimation (section IV: Kalman)."""
