# The flight of uav3d_sim.yaml into the unknown: sim_plant holds the true map and a lidar on the robot;
# map_server builds the map from the lidar's points alone (make demo-unknown; lcbf-sim --unknown).
/**/map_server:
  ros__parameters:
    source: pointcloud
    bounds_min: [0.0, 0.0, 0.0]
    bounds_max: [30.0, 30.0, 30.0]
    voxel_size: 0.25
    hit_threshold: 2
    clear_by_rays: true
    publish_period: 0.5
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
    gamma: 1.0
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
    map_file: maps/uav3d_cluttered_a.yaml
    sensor: lidar
    sensor_range: 6.0
    sensor_rate: 10.0
    sensor_fov: 180.0                # the whole sphere: with +-45 degrees a vertical climb met a cube above it unseen
/**/lcbf_sim:
  ros__parameters:
    goal: [27.0, 27.0, 27.0]
    duration: 150.0
    seed: 0
