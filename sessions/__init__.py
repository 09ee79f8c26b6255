"""Skin sources, participant protocol, session runner and the command-line interface."""
