# Table I(c): the DJI Robomaster TT (Tello Talent) in the 4 x 4 x 4 m room of 0.38 m cubes, b = 2.0.
# The model (tello_translational) is the translational subsystem under the Tello's own autopilot:
# per ENU axis p' = v, v' = (gain u - v) / tau with u the rc stick fraction.  model_constants are
# [gain_xy (m/s), gain_z (m/s), tau_xy (s), tau_z (s), stick_max]; fit them to your drone with
# scripts/fit_tello.py on a recording, and keep the three copies below equal (one per node).
/**/map_server:
  ros__parameters:
    map_file: maps/tello_room.yaml
/**/planner:
  ros__parameters:
    model: tello_translational
    model_constants: [1.0, 0.8, 0.5, 0.3, 1.0]
    grid_cell: 0.2
    robot_radius: 0.2
    bounds_are_walls: true           # the room: floor, ceiling and walls are obstacles
    plan_clearance: 0.15
    replan_distance: 0.4
    goal_tolerance: 0.2
    approach_radius: 0.5
    seed: 0
/**/safety_filter:
  ros__parameters:
    model: tello_translational
    model_constants: [1.0, 0.8, 0.5, 0.3, 1.0]
    b: 2.0
    dq: 0.2
    robot_radius: 0.2
    bounds_are_walls: true           # the room: floor, ceiling and walls are obstacles
    gamma: 1.0
    eps: 0.001
    switch_period: 0.01
    state_timeout: 0.3
    nominal_timeout: 0.1
/**/sim_plant:
  ros__parameters:
    model: tello_translational
    model_constants: [1.0, 0.8, 0.5, 0.3, 1.0]
    start: [0.5, 0.5, 1.0]
    robot_radius: 0.2
    bounds_are_walls: true           # a collision with the floor, the ceiling or a wall counts
/**/lcbf_sim:
  ros__parameters:
    goal: [3.5, 3.5, 1.6]
    duration: 60.0
    seed: 0
/**/tello_bridge:
  ros__parameters:
    tello_host: 192.168.10.1
    rc_rate: 20.0
    cmd_timeout: 0.1
    link_timeout: 0.5
    command_timeout: 2
    command_retries: 2
    battery_land_threshold: 15
    keepalive_period: 5.0
    pose_source: velocity
    origin: [0.5, 0.5, 0.0]
