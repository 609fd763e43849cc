# Four obstacles, three of them moving in each of motion's forms (spline keyframes, velocity, waypoints):
# tests/test_movers.py and tests/test_quality.py.
name: crossing
bounds: [-6, -6, 10, 6]
start: [0, 0]
goal: [5, 0]
obstacles:
  - {type: box, xy: [3, -3], size: [1, 0.6], yaw: 0.3}
  - {type: cylinder, radius: 0.4, motion: {keyframes: [[0, 2, 4], [3, 2, -4], [5, 4, -1], [8, 2, 4]],
     interpolation: spline}}
  - {type: box, xy: [-3, 3], size: [0.6, 0.8], motion: {velocity: [1.1, -0.7]}}
  - {type: cylinder, radius: 0.3, motion: {waypoints: [[-2, -4], [-2, 4]], speed_m_s: 1.5}}
