# The 4 x 4 x 4 m hardware room of Table I(c): 0.38 m cubes (e.g. stacked boxes on stands).
frame_id: map
bounds: {min: [0.0, 0.0, 0.0], max: [4.0, 4.0, 4.0]}
obstacles:
  - {center: [1.2, 1.0, 1.0], size: 0.38}
  - {center: [1.2, 2.0, 1.4], size: 0.38}
  - {center: [1.2, 3.0, 1.0], size: 0.38}
  - {center: [2.0, 1.5, 1.2], size: 0.38}
  - {center: [2.0, 2.5, 0.8], size: 0.38}
  - {center: [2.0, 2.0, 2.0], size: 0.38}
  - {center: [2.8, 1.0, 1.4], size: 0.38}
  - {center: [2.8, 2.0, 1.0], size: 0.38}
  - {center: [2.8, 3.0, 1.2], size: 0.38}
  - {center: [1.6, 2.5, 2.2], size: 0.38}
  - {center: [2.4, 1.5, 2.4], size: 0.38}
