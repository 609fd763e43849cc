name: fig5c
description: Paper Fig. 5c. A complex field of many obstacles between robot and goal.
bounds: [-3, -4, 16, 10]
start: [0, 0]
goal: [13, 6]
obstacles:
  - {type: cylinder, xy: [2.5, 1.0], radius: 0.5}
  - {type: cylinder, xy: [4.0, 3.2], radius: 0.6}
  - {type: cylinder, xy: [5.2, 0.2], radius: 0.5}
  - {type: cylinder, xy: [6.8, 2.8], radius: 0.7}
  - {type: cylinder, xy: [8.0, 5.6], radius: 0.5}
  - {type: cylinder, xy: [8.6, 0.9], radius: 0.5}
  - {type: cylinder, xy: [10.2, 3.4], radius: 0.6}
  - {type: cylinder, xy: [11.2, 7.0], radius: 0.4}
  - {type: cylinder, xy: [11.8, 1.8], radius: 0.4}
