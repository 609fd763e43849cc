name: fig2
description: >-
  Paper Fig. 2, the goal not reachable: an obstacle beside the goal, so that near the goal
  the robot closes on the obstacle too and classic repulsion holds it off the goal.
bounds: [-3, -4, 12, 6]
start: [0, 0]
goal: [8, 0]
obstacles:
  - {type: cylinder, xy: [8.7, 1.3], radius: 0.5}
