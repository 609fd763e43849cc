"""Access to PyBullet: a private DIRECT client, with the engine's C-level chatter silenced.

PyBullet prints URDF warnings to the process's stdout from C, which would corrupt
`--json` output; everything that can print runs inside `quiet_native_output()`.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator
from typing import Any


@contextlib.contextmanager
def quiet_native_output() -> Iterator[None]:
    """Send file descriptors 1 and 2 to /dev/null for the duration (C code included)."""
    if os.environ.get("TESTBED_NATIVE_OUTPUT") == "1":  # debugging aid: keep the engine's output
        yield
        return
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        yield
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, devnull):
            os.close(fd)


def pybullet_module() -> Any:
    with quiet_native_output():
        import pybullet

    return pybullet


def direct_client() -> Any:
    """A new physics server owned by the caller; never the global client."""
    pybullet = pybullet_module()
    from pybullet_utils import bullet_client

    with quiet_native_output():
        return bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
