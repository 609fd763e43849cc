"""The physics engine, owned by one object per simulation (a private PyBullet DIRECT client)."""
