# A velocity-commanded robot (velocity_setpoint: p' = v, v' = (u - v) / tau per axis, u in m/s) behind
# the cmd_vel interface: put safety_filter between any velocity source (teleop_twist_keyboard, a Nav2
# controller, a PX4 offboard bridge) publishing geometry_msgs/TwistStamped on cmd_vel_nominal and the
# robot listening on cmd_vel.  sim_plant plays the robot in a room with a wall and a door.
/**/map_server:
  ros__parameters:
    map_file: maps/velocity_walls.yaml
/**/planner:
  ros__parameters:
    model: velocity_setpoint
    grid_cell: 0.5
    robot_radius: 0.2
    plan_clearance: 0.3
    approach_radius: 1.0
/**/safety_filter:
  ros__parameters:
    model: velocity_setpoint
    b: 1.0
    dq: 0.2
    robot_radius: 0.2
    gamma: 1.0
    switch_period: 0.01
    state_timeout: 0.1
    nominal_timeout: 0.0          # the cmd_vel interface's default: 0.5 s
    enable_stamped_cmd_vel: true
/**/sim_plant:
  ros__parameters:
    model: velocity_setpoint
    start: [2.0, 6.0, 1.5]
    robot_radius: 0.2
    enable_stamped_cmd_vel: true
/**/lcbf_sim:
  ros__parameters:
    goal: [10.5, 10.0, 1.0]
    duration: 60.0
