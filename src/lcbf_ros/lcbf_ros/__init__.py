"""ROS 2 nodes of the Lyapunov-CBF safety filter; the mathematics lives in lcbf_core."""
