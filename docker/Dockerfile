# The robot image: ROS 2 Jazzy from the official base, our packages built with colcon.
# Not built in CI (no container engine there); build on the robot or a workstation:
#   docker build -f docker/Dockerfile -t atrv-door-opener .
#   docker run --rm -it --network host --device /dev/ttyUSB0 --device /dev/ttyACM0 \
#     atrv-door-opener ros2 run atrv_base_bridge base_bridge --ros-args \
#     --params-file /ws/config/hardware.yaml
FROM ros:jazzy

SHELL ["/bin/bash", "-c"]
WORKDIR /ws
COPY src/ /ws/src/
COPY config/ /ws/config/

# mujoco and mcap have no rosdep keys: skipped there, installed with pip (mujoco only matters
# for running the simulator on this image).
RUN apt-get update \
 && rosdep update --rosdistro jazzy \
 && rosdep install --from-paths src --ignore-src -y --rosdistro jazzy --skip-keys "python3-mujoco python3-mcap python3-mcap-ros2-support" \
 && apt-get install -y --no-install-recommends python3-pip \
 && pip3 install --break-system-packages mcap==1.6.0 mcap-ros2-support==0.6.0 mujoco==3.3.7 \
 && rm -rf /var/lib/apt/lists/*

RUN source /opt/ros/jazzy/setup.bash && colcon build --symlink-install

COPY docker/entrypoint.sh /entrypoint.sh
ENTRYPOINT ["/entrypoint.sh"]
CMD ["bash"]
