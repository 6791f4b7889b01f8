# Sensors (marstrav.sim.sensors.SensorsConfig). Extrinsics relative to base_link:
# xyz_m and rpy_deg with R = Rz(yaw) Ry(pitch) Rx(roll); pitch 15 = tilted 15 deg down.
lidar:  # Livox MID-360
  frame_id: lidar_link
  extrinsic: {xyz_m: [0.25, 0.0, 0.45], rpy_deg: [0.0, 15.0, 0.0]}
  rate_hz: 10.0  # the MID-360 default; the paper's text says 30 Hz
  points_per_s: 200000.0  # the MID-360's rate, as in the paper; sparser scans leave KISS-ICP without geometry
  elevation_min_deg: -7.0
  elevation_max_deg: 52.0
  range_min_m: 0.1
  range_max_m: 70.0
  range_noise_std_m: 0.02
  slice_s: 0.01  # rays cast per time slice (two physics steps), each from the pose of its time
  ray_backend: embree  # embree (ground BVH) + MuJoCo (rocks) | mujoco: same hits, embree ~10x faster
camera:  # RealSense D455 colour stream
  frame_id: camera_optical
  link_frame_id: camera_link
  extrinsic: {xyz_m: [0.33, 0.0, 0.30], rpy_deg: [0.0, 15.0, 0.0]}
  width_px: 320  # 1280 at paper scale
  height_px: 240  # 720 at paper scale
  rate_hz: 5.0  # 30 at paper scale
  hfov_deg: 90.0
  vfov_deg: 65.0
imu:  # WHEELTEC N100
  frame_id: imu_link
  extrinsic: {xyz_m: [0.0, 0.0, 0.10], rpy_deg: [0.0, 0.0, 0.0]}
  rate_hz: 200.0
  accel_noise_std_mps2: 0.01
  gyro_noise_std_rps: 0.001
  accel_bias_std_mps2: 0.005
  gyro_bias_std_rps: 0.0005
ground_truth:
  frame_id: base_link
  parent_frame_id: map
  rate_hz: 50.0
