"""A job function whose module takes 4 s to import: a worker's start-up, which no episode's wall-time limit may
charge to the episode (tests/test_compare.py)."""

import time

time.sleep(4.0)


def double(x: int) -> int:
    return 2 * x
