# An empty 20 x 20 m planar arena: the swap of lcbf-sim --swarm (docs/swarm.md), robots among robots alone.
frame_id: map
bounds: {min: [0.0, 0.0], max: [20.0, 20.0]}
obstacles: []
