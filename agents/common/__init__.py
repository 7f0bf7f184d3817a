"""Shared parts of the learned agents: networks, checkpoint I/O, worker-process settings."""
