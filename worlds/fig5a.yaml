name: fig5a
description: Paper Fig. 5a. A large obstacle between robot and goal, a little off their line.
bounds: [-3, -4, 15, 7]
start: [0, 0]
goal: [12, 3]
obstacles:
  - {type: cylinder, xy: [6, 1.4], radius: 1.0}
