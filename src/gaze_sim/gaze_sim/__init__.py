"""Simulated pan-tilt motor/encoder driver: the plant of eq. (5) with saturation and quantisation."""
