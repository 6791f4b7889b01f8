# ROS 2 topic names: what the simulator writes and every later stage reads. Point them
# at a real rover's bags, e.g. `topics.lidar=/ouster/points`. A CompressedImage camera
# topic (image_transport names it .../compressed) is read by the same `camera` key.
# Defaults mirror marstrav.io.bags.Topics (a test keeps the two equal).
_target_: marstrav.io.bags.Topics
lidar: /livox/lidar
camera: /camera/color/image_raw
camera_info: /camera/color/camera_info
imu: /imu/data
odometry: /ground_truth/odom
tf_static: /tf_static
tf: /tf  # moving frames, for viewers: map -> base_link (simulator), odom -> base_link (odometry bags)
