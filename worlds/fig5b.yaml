name: fig5b
description: >-
  Paper Fig. 5b. A narrow passage: two obstacles either side of the straight line, 1.7 m
  apart surface to surface (the Husky is 0.68 m wide; its footprint circle 1.24 m).
bounds: [-3, -5, 15, 5]
start: [0, 0]
goal: [12, 0]
obstacles:
  - {type: cylinder, xy: [6, 1.35], radius: 0.5}
  - {type: cylinder, xy: [6, -1.35], radius: 0.5}
