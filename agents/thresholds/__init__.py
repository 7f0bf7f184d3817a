"""Threshold agents: Algorithm 1 (priority guidance), XPG-RL, its ablations and the scripted references."""
