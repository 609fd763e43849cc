"""PyBullet testbed: worlds, simulation, sensing, episodes and reports."""

__version__ = "0.3.0.dev18"  # part of every episode's key: results of another release are never mixed in
