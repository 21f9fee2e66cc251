# The robot image: ROS 2 Jazzy from the official base, our packages built with colcon.
# Not built in CI (no container engine there); build on the robot or a workstation:
#   docker build -f docker/Dockerfile -t atrv-door-opener .
#   docker run --rm -it --network host --device /dev/ttyUSB0 --device /dev/ttyACM0 \
#     atrv-door-opener ros2 run atrv_base_bridge base_bridge --ros-args \
#     --params-file /ws/install/atrv_bringup/share/atrv_bringup/config/hardware.yaml
# Only the robot's packages go in: the simulator, the door_trials tooling and the test helpers
# stay on development machines.
FROM ros:jazzy

SHELL ["/bin/bash", "-c"]
WORKDIR /ws
COPY src/ /ws/src/
ARG ROBOT_PACKAGES="atrv_common atrv_base_bridge clutch_arm_driver door_opening_behavior atrv_recorder atrv_bringup atrv_description"

# mcap has no rosdep key: skipped there, installed with pip.
RUN apt-get update \
 && rosdep update --rosdistro jazzy \
 && rosdep install --from-paths $(printf 'src/%s ' $ROBOT_PACKAGES) --ignore-src -y --rosdistro jazzy \
      --dependency-types exec --skip-keys "python3-mcap" \
 && apt-get install -y --no-install-recommends python3-pip \
 && pip3 install --break-system-packages mcap==1.6.0 \
 && rm -rf /var/lib/apt/lists/*

RUN source /opt/ros/jazzy/setup.bash && colcon build --packages-select $ROBOT_PACKAGES

COPY docker/entrypoint.sh /entrypoint.sh
ENTRYPOINT ["/entrypoint.sh"]
CMD ["bash"]
