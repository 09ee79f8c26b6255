"""Sensation and perception layers: skin frames -> contacts -> Bayesian touch posterior -> decision."""
