# Ground station image: ROS 2 Jazzy with the lcbf workspace built by colcon.
# There is no Docker engine on our development machines, so this has not been built there; it follows
# the package.xml files (rosdep) and requirements.txt (the pins of what rosdep cannot install).
#   docker build -f docker/Dockerfile -t lcbf .
#   docker run --rm -it --network host lcbf            # runs the demo
FROM ros:jazzy

WORKDIR /ws
COPY src/ src/
COPY config/ config/
COPY requirements.txt constraints.txt ./
# Every dependency the package.xml files declare, by rosdep key (mcap-ros2-support installs with pip).
RUN apt-get update \
    && rosdep update --rosdistro jazzy \
    && rosdep install --from-paths src --ignore-src -y --rosdistro jazzy \
    && rm -rf /var/lib/apt/lists/*
# What has no rosdep key (djitellopy), pinned as in requirements.txt.
RUN pip3 install --break-system-packages --no-deps \
        "$(grep '^djitellopy==' requirements.txt)"
RUN . /opt/ros/jazzy/setup.sh && colcon build --base-paths src

COPY docker/entrypoint.sh /entrypoint.sh
ENTRYPOINT ["/entrypoint.sh"]
# The demo writes its outputs under the working directory.
CMD ["ros2", "run", "lcbf_ros", "demo"]
