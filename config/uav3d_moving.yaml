# uav3d_sim.yaml with 5 cubes of 1 m moving at 0.5 m/s among the static ones (docs/moving.md); the
# filter takes their velocities (dD/dt), so gamma is 20: (18) binds only near h = 0 (gamma dt = 0.2 < 1).
/**/map_server:
  ros__parameters:
    map_file: maps/uav3d_cluttered_a.yaml
    reveal_radius: 0.0
    moving_count: 5
    moving_speed: 0.5
    moving_size: 1.0
    moving_period: 0.1
/**/planner:
  ros__parameters:
    model: uav10
    grid_cell: 0.5
    robot_radius: 0.2
    plan_clearance: 0.5
    replan_distance: 1.0
    goal_tolerance: 0.5
    approach_radius: 2.0
    seed: 0
/**/safety_filter:
  ros__parameters:
    model: uav10
    b: 1.5
    # Table I's b with Q = R = I is refuted by its certificate of eq. (9) (lcbf-check: a 2.2 rad tilt in the
    # level set where no input decreases V). Weights that certify it exist but fly worse under delay
    # (docs/lcbf-sim.md), so this config flies it as the paper does, with the counter-example logged.
    uncertified_b: warn
    dq: 0.2
    robot_radius: 0.2
    gamma: 20.0
    eps: 0.001
    switch_period: 0.01
    dt_min: 0.001
    qp_solver: closed_form
    state_timeout: 0.05
/**/sim_plant:
  ros__parameters:
    model: uav10
    start: [2.0, 2.0, 2.0]
    integration_step: 0.001
    odom_rate: 100.0
    noise: 0.0
    delay: 0.0
    robot_radius: 0.2
/**/lcbf_sim:
  ros__parameters:
    goal: [27.0, 27.0, 27.0]
    duration: 150.0
    seed: 0
