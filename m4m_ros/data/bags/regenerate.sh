#!/bin/sh
# Re-records the perception bag scene_<ID>/ of a reference scene: about 3 s of /detections from
# scene_publisher at 5 Hz, MCAP, with the project's own recorder. The object database
# (config/object_database.yaml) must hold the scene's classes ref<ID>_obj<N>, and
# config/scene_ingestion.yaml's ooi_id must be the scene's object of interest for the bag to be
# ingested. A README.md in the bag folder is kept. Run from the repository root:
#   sh m4m_ros/data/bags/regenerate.sh 100013
set -e
if [ $# -ne 1 ]; then
    echo "usage: sh m4m_ros/data/bags/regenerate.sh SCENE_ID" >&2
    exit 2
fi
SCENE=$1
VENV=${VENV:-.venv}
BAG=m4m_ros/data/bags/scene_$SCENE
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-42}
TMP=m4m_ros/data/bags/.recording_$SCENE
NEW=$TMP/scene_$SCENE
rm -rf "$TMP"
mkdir "$TMP"
"$VENV/bin/scene_publisher" --ros-args --params-file config/scene_publisher.yaml \
    -p scene:="'$SCENE'" &
PUBLISHER=$!
trap 'kill -INT $PUBLISHER; wait $PUBLISHER' EXIT
"$VENV/bin/m4m_bag_record" "$NEW" --topics /detections --duration 3
if [ -f "$BAG/README.md" ]; then
    mv "$BAG/README.md" "$NEW/"
fi
rm -rf "$BAG"
mv "$NEW" "$BAG"
rmdir "$TMP"
