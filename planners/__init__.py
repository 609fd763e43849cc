"""Planners: plain numpy code that never imports a physics engine."""
