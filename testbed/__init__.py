"""PyBullet testbed: worlds, simulation, sensing, episodes and reports."""

__version__ = "0.1.0"
