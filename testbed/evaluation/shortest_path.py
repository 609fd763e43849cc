"""The shortest collision-free path for a disc robot: the baseline of `length_ratio`.

The tangent graph and its search live in planners.shortest (planners never import the
testbed); here is the World-level optimum, cached in memory and on disk.
"""

from __future__ import annotations

import hashlib
import json
import math
import tempfile
from functools import lru_cache
from pathlib import Path

import numpy as np

from planners.shortest import MAX_DISCS, ShortestPath, shortest_path
from testbed.scenario.shapes import grown_shapes
from testbed.scenario.world import World
from testbed.scenario.writer import write_atomically

__all__ = ["MAX_DISCS", "ShortestPath", "optimal_path", "shortest_path"]

ALGORITHM_VERSION = 2  # part of the cache key: raise it when the optimum's definition changes


@lru_cache(maxsize=128)
def _optimal(world: World, radius_m: float, goal_radius_m: float) -> ShortestPath:
    key = json.dumps([world.content_sha256, radius_m, goal_radius_m, ALGORITHM_VERSION])
    path = Path(tempfile.gettempdir()) / "testbed-optimum-cache" / (hashlib.sha256(key.encode()).hexdigest()[:24]
                                                                   + ".json")
    try:
        data = json.loads(path.read_text())
        return ShortestPath(float(data["length_m"]), np.array(data["waypoints"], dtype=float).reshape(-1, 2))
    except (OSError, ValueError, KeyError, TypeError):
        pass  # not there yet, or unreadable: compute it again
    result = shortest_path(world.start, world.goal, grown_shapes(world, radius_m), goal_radius_m)
    text = json.dumps({"length_m": result.length_m if math.isfinite(result.length_m) else str(result.length_m),
                       "waypoints": result.waypoints.tolist()})
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomically(path, text)
    except OSError:
        pass  # a cache that cannot be written (a full disk, another user's folder) only costs time
    return result


def optimal_path(world: World, footprint_radius_m: float, goal_radius_m: float = 0.0) -> ShortestPath:
    """The optimum for a disc robot of `footprint_radius_m` to the goal disc of `goal_radius_m`.

    Computed once per world content, footprint and goal radius: kept in memory per process and
    on disk in the temp folder, so every worker and every later run reuses it.
    """
    return _optimal(world, float(footprint_radius_m), float(goal_radius_m))
