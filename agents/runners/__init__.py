"""Runners over any registered agent: evaluation sweeps, training, explained demos."""
