name: fig1b
description: >-
  Paper Fig. 1b. An obstacle on the line between robot and goal, far from the goal:
  attraction and repulsion are collinear and cancel in front of it (a local minimum).
bounds: [-3, -5, 15, 5]
start: [0, 0]
goal: [12, 0]
obstacles:
  - {type: cylinder, xy: [5, 0], radius: 0.8}
