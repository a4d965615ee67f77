# Tracker settings for TUM RGB-D (hand-held Kinect, 640x480 at 30 Hz): DROID-SLAM's TUM evaluation values
# (../shared/notes/reference.md), on top of tracker_default.yaml. Pass both, this one last:
#   hislam_run --format tum --config deploy/config/tracker_default.yaml --config deploy/config/tracker_tum.yaml ...
# Only the keys that differ from the defaults are here.

# Keyframe candidate above 1.5 px mean flow at 1/8 resolution (default 2.4): the hand-held camera turns
# quickly, and a denser keyframe chain keeps consecutive keyframes matchable. On the 17-frame 1 Hz subset of
# fr3/long_office_household (tum_fr3_long_office_17) the default left a 19.5 deg / 0.81 m gap between two
# keyframes that broke the chain (ATE 16.8 cm full, 11 keyframes); with these settings 15 keyframes and
# ATE 1.07 cm full / 0.79 cm keyframes (CPU, 512x384).
flow_threshold: 1.5
# Proximity edges below frame distance 12 (default 16).
proximity_threshold: 12.0
# Keyframe N-2 dropped when its neighbours are closer than 2 x 2.0 (default 2 x 4.0).
keyframe_removal_threshold: 4.0
