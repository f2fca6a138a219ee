# A ground station on the host network: the four nodes as separate services sharing one
# parameter file, visible to every ROS 2 machine on the LAN (same ROS_DOMAIN_ID).
x-node: &node
  image: lcbf
  build: {context: .., dockerfile: docker/Dockerfile}
  network_mode: host
  ipc: host
  environment: {ROS_DOMAIN_ID: "${ROS_DOMAIN_ID:-0}"}
# The parameter files are the installed ones: $(ros2 pkg prefix --share lcbf_ros)/config.

services:
  map_server:
    <<: *node
    command: [ros2, run, lcbf_ros, map_server, --ros-args, --params-file, /ws/install/lcbf_ros/share/lcbf_ros/config/uav3d_sim.yaml]
  planner:
    <<: *node
    command: [ros2, run, lcbf_ros, planner, --ros-args, --params-file, /ws/install/lcbf_ros/share/lcbf_ros/config/uav3d_sim.yaml]
  safety_filter:
    <<: *node
    command: [ros2, run, lcbf_ros, safety_filter, --ros-args, --params-file, /ws/install/lcbf_ros/share/lcbf_ros/config/uav3d_sim.yaml]
  sim_plant:
    <<: *node
    command: [ros2, run, lcbf_ros, sim_plant, --ros-args, --params-file, /ws/install/lcbf_ros/share/lcbf_ros/config/uav3d_sim.yaml]
