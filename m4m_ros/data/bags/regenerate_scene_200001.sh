#!/bin/sh
# Re-records the demo bag scene_200001/ (about 3 s of /detections from scene_publisher, reference
# scene 200001, 5 Hz, MCAP) with the project's own recorder. Run from the repository root:
#   sh m4m_ros/data/bags/regenerate_scene_200001.sh
set -e
VENV=${VENV:-.venv}
BAG=m4m_ros/data/bags/scene_200001
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-42}
rm -rf "$BAG"
"$VENV/bin/scene_publisher" --ros-args --params-file config/scene_publisher.yaml \
    -p scene:="'200001'" &
PUBLISHER=$!
trap 'kill -INT $PUBLISHER; wait $PUBLISHER' EXIT
"$VENV/bin/m4m_bag_record" "$BAG" --topics /detections --duration 3
