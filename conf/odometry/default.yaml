# Rover trajectory for the labels (marstrav.odometry; OdometryConfig refuses unknown keys).
# Output: pose of base_frame in world_frame, gravity-aligned (z up), origin at the first
# base pose, first heading = x (yaw 0).
source: kiss_icp          # kiss_icp | ground_truth (the bag's nav_msgs/Odometry, for comparison)
# KISS-ICP 1.3.0: load_config(None) defaults, then these; the voxel was chosen against ground
# truth on training routes only (README, "Odometry settings").
max_range_m: 40.0         # points beyond are dropped (the MID-360's rated range at 10 % reflectivity)
min_range_m: 0.5          # closer points are dropped (rover body, dust)
voxel_size_m: 0.6         # KISS-ICP map voxel (its own rule, max_range_m / 100, gives 0.4): on 6 training
                          # routes 0.6 m halved ms/scan, ATE 0.24 vs 0.22 m, final drift 3.1 vs 4.6 % (README)
# Chosen on 12 training segments per terrain against ground truth (README, "ICP start
# and deskewing"): KISS-ICP's constant-velocity guess ran plains routes away (ATE median
# 0.149 m, mean 0.710, 3 of 12 over 0.5 m); starting at the last pose gave 0.110 / 0.134,
# and without deskew 0.059 / 0.066 (rocky 0.045 / 0.052, against 0.103 / 0.143).
# The gyro's rotation since the last scan turns that start (a loosely coupled use of the
# IMU, as LiDAR-inertial odometry does): ATE mean 0.075 -> 0.072 m on plains and 0.069 ->
# 0.066 on rocky ground, same 12 training segments per terrain, another draw of bags
# (reports/benchmarks/odometry_guess_gyro.json).
initial_guess: gyro       # gyro | last_pose | constant_velocity (KISS-ICP's own prediction)
deskew: false             # KISS-ICP motion compensation with the per-point times; made ATE worse here
max_threads: 1            # per bag; the stage runs collect.n_jobs bags at once (0: every core)
gravity_init_s: 0.5       # mean IMU specific force over this long after the first scan sets roll/pitch
min_frames: 2             # fewer scans on the LiDAR topic is an error
base_frame: base_link
lidar_frame: lidar_link   # must equal the point clouds' header frame_id (or theirs be empty)
imu_frame: imu_link       # same for the IMU messages
world_frame: odom         # REP 105: continuous, drifting odometry frame
metrics:
  segment_length_m: 10.0  # KITTI-style relative error over segments of this path length
  min_distance_m: 0.1     # a path shorter than this is stationary: drift not computed
