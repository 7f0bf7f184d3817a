"""Agents: the protocol every agent follows, the registry of names, and their implementations."""
