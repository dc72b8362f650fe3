"""How good a motion is: the minimum-time bound and saccade metrics (section VI)."""
