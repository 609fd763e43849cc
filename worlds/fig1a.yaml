name: fig1a
description: >-
  Paper Fig. 1a (GNRON). Robot, goal and obstacle on one line, the obstacle just beyond
  the goal: the goal lies inside the obstacle's influence, so classic repulsion is not
  zero there and the classic field's minimum is short of the goal.
bounds: [-3, -4, 13, 4]
start: [0, 0]
goal: [8, 0]
obstacles:
  - {type: cylinder, xy: [9.3, 0], radius: 0.4}
