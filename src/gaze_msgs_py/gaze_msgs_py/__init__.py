"""Wire contract of the gaze head: topic names, message types, QoS, conversions and validation."""
