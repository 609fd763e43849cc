name: fig1c
description: >-
  Paper Fig. 1c. Several obstacles around the goal, their repulsion together balancing
  the attraction before the goal is reached.
bounds: [-3, -5, 15, 5]
start: [0, 0]
goal: [10, 0]
obstacles:
  - {type: cylinder, xy: [10, 1.6], radius: 0.35}
  - {type: cylinder, xy: [10, -1.6], radius: 0.35}
  - {type: cylinder, xy: [11.5, 0.9], radius: 0.35}
  - {type: cylinder, xy: [11.5, -0.9], radius: 0.35}
