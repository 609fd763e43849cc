name: fig67
description: >-
  Paper Fig. 6/7, the comparative experiment: start (0, 0), goal (13.5, 12), 10 obstacles
  (the paper gives neither their positions nor radii; these are ours).
bounds: [-3, -3, 17, 15]
start: [0, 0]
goal: [13.5, 12]
time_limit_s: 120
obstacles:
  - {type: cylinder, xy: [2.2, 1.6], radius: 0.5}
  - {type: cylinder, xy: [3.6, 4.4], radius: 0.6}
  - {type: cylinder, xy: [5.4, 3.4], radius: 0.5}
  - {type: cylinder, xy: [6.2, 6.6], radius: 0.7}
  - {type: cylinder, xy: [8.2, 5.0], radius: 0.5}
  - {type: cylinder, xy: [7.4, 9.4], radius: 0.5}
  - {type: cylinder, xy: [9.6, 8.4], radius: 0.6}
  - {type: cylinder, xy: [10.6, 11.0], radius: 0.5}
  - {type: cylinder, xy: [11.6, 6.8], radius: 0.5}
  - {type: cylinder, xy: [12.4, 9.6], radius: 0.5}
