#!/usr/bin/env bash
# Sources ROS 2 Jazzy and the colcon workspace, then runs the given command.
set -e
source /opt/ros/jazzy/setup.bash
source /ws/install/setup.bash
exec "$@"
