# Cluttered 30 x 30 x 30 m map in the spirit of Fig. 4 (left): 300 seeded 2 m cubes.
frame_id: map
bounds: {min: [0.0, 0.0, 0.0], max: [30.0, 30.0, 30.0]}
random:
  count: 300
  size: 2.0
  seed: 1
  clear: [[2.0, 2.0, 2.0], [27.0, 27.0, 27.0], [2.0, 27.0, 2.0], [27.0, 2.0, 27.0]]
  clear_radius: 1.5
