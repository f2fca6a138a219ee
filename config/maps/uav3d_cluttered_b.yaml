# Cluttered 30 x 30 x 30 m map in the spirit of Fig. 4 (right): a wall of cubes at x = 15 with
# gaps, plus 200 seeded 2 m cubes.
frame_id: map
bounds: {min: [0.0, 0.0, 0.0], max: [30.0, 30.0, 30.0]}
obstacles:
  - {center: [15.0, 5.0, 5.0], size: 2.0}
  - {center: [15.0, 5.0, 15.0], size: 2.0}
  - {center: [15.0, 5.0, 25.0], size: 2.0}
  - {center: [15.0, 15.0, 5.0], size: 2.0}
  - {center: [15.0, 15.0, 15.0], size: 2.0}
  - {center: [15.0, 15.0, 25.0], size: 2.0}
  - {center: [15.0, 25.0, 5.0], size: 2.0}
  - {center: [15.0, 25.0, 15.0], size: 2.0}
  - {center: [15.0, 25.0, 25.0], size: 2.0}
random:
  count: 200
  size: 2.0
  seed: 2
  clear: [[2.0, 2.0, 2.0], [27.0, 27.0, 27.0], [2.0, 27.0, 2.0], [27.0, 2.0, 27.0]]
  clear_radius: 1.5
