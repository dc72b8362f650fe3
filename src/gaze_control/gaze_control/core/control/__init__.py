"""Control laws of section V: state space (17)-(21), sliding mode (22), (38), (39), the hybrid switch (V-C)."""
