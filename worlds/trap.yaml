name: trap
description: >-
  Not from the paper: a concave U-shaped trap open towards the robot, the goal behind it.
  No reactive potential field is expected to get out; a global planner goes round.
bounds: [-4, -7, 14, 7]
start: [0, 0]
goal: [10, 0]
obstacles:
  - {type: box, xy: [5.0, 0.0], size: [0.4, 5.4]}
  - {type: box, xy: [3.5, 2.5], size: [3.4, 0.4]}
  - {type: box, xy: [3.5, -2.5], size: [3.4, 0.4]}
