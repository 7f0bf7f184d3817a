"""Pixel-wise baselines (VPG family): heightmap observations, (primitive, rotation, pixel) actions, Q-map agents."""
