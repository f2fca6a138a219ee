# Table I(a): the planar two-rotor (19) in a cluttered 25 x 25 m map.
# Q and R are ours (the paper gives none): with Q = diag(1, 1, 1, 1, 10, 10) and R = 10 I, sampling
# finds no state with V <= b = 4 where the input box cannot make V decrease (clf.decrease_violations);
# with Q = I, R = I about 8% of such states fail and the QP turns infeasible in flight.
/**/map_server:
  ros__parameters:
    map_file: maps/planar_cluttered.yaml
/**/planner:
  ros__parameters:
    model: planar_two_rotor
    grid_cell: 0.5
    robot_radius: 0.2
    plan_clearance: 0.5
    replan_distance: 1.0
    goal_tolerance: 0.5
    approach_radius: 2.0
    seed: 0
/**/safety_filter:
  ros__parameters:
    model: planar_two_rotor
    b: 4.0
    dq: 0.2
    robot_radius: 0.2
    gamma: 1.0
    eps: 0.001
    switch_period: 0.01
    lqr_q_diag: [1.0, 1.0, 1.0, 1.0, 10.0, 10.0]
    lqr_r_diag: [10.0, 10.0]
/**/sim_plant:
  ros__parameters:
    model: planar_two_rotor
    start: [2.0, 2.0]
    robot_radius: 0.2
/**/lcbf_sim:
  ros__parameters:
    goal: [22.0, 22.0]
    duration: 120.0
    seed: 0
