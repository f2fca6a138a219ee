# The 4 x 4 x 4 m room of tello_room.yaml without its cubes: the Tello swap of demo-tello-swarm (docs/swarm.md).
frame_id: map
bounds: {min: [0.0, 0.0, 0.0], max: [4.0, 4.0, 4.0]}
obstacles: []
