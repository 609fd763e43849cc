"""From lidar scans to the obstacle estimate a controller sees."""
