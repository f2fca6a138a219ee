# Cluttered 25 x 25 m planar map in the spirit of Fig. 2-3 (the paper gives no layout).
# y is up (gravity acts along -y); 2 m cubes, seeded, kept off the start and goal points.
frame_id: map
bounds: {min: [0.0, 0.0], max: [25.0, 25.0]}
random:
  count: 20
  size: 2.0
  seed: 3
  clear: [[2.0, 2.0], [22.0, 22.0], [2.0, 22.0], [22.0, 2.0], [2.0, 12.0], [22.0, 12.0], [12.0, 2.0], [12.0, 22.0]]
  clear_radius: 1.5
