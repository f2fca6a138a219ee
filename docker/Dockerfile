# Ground station image: ROS 2 Jazzy with the lcbf workspace built by colcon.
# Not buildable on the development machines (no Docker engine there); kept short and conventional.
#   docker build -f docker/Dockerfile -t lcbf .
#   docker run --rm -it --network host lcbf            # runs the demo
FROM ros:jazzy

RUN apt-get update && apt-get install -y --no-install-recommends \
        python3-pip python3-numpy python3-scipy python3-yaml python3-matplotlib \
    && rm -rf /var/lib/apt/lists/*
# proxsuite, djitellopy and the MCAP writer are not in Ubuntu's archive.
RUN pip3 install --break-system-packages proxsuite==0.8.0 djitellopy==2.5.0 mcap==1.6.0 mcap-ros2-support==0.6.0

WORKDIR /ws
COPY src/ src/
COPY config/ config/
RUN . /opt/ros/jazzy/setup.sh && colcon build --base-paths src

COPY docker/entrypoint.sh /entrypoint.sh
ENTRYPOINT ["/entrypoint.sh"]
CMD ["ros2", "run", "lcbf_ros", "demo", "--config", "config/uav3d_sim.yaml", "--out", "out/demo"]
