# The dataset stage (marstrav.data.build.DatasetConfig; unknown keys are refused).
# Inputs come from paths.bags (manifests), paths.odometry (the poses the labels used,
# odometry.source) and paths.labels (tc_map.npz per bag); the BEV grid from bev, the
# label crop from labels.crop.
out_dir: ${paths.dataset}
metrics_path: ${paths.reports}/metrics/dataset.json
lidar_stride: 1              # every k-th scan of a bag becomes a frame (1: all, 10 Hz)
image_hw: [240, 320]         # [H, W] stored images are resized to (cv2 INTER_AREA); null: as recorded
crop_to_grid: true           # keep points inside the BEV grid's x/y/z box (the pillar volume)
max_points_per_frame: null   # cap per frame; a random subset seeded by (seed, frame id)
deskew: true                 # move each point to the scan stamp with the poses (per-point times)
max_camera_dt_s: 0.15        # nearest camera frame farther from the scan stamp: frame skipped (5 Hz: <= 0.1 s)
min_camera_depth_m: 0.1      # points closer than this in front of the camera stay uncoloured
frames_per_shard: 256
# Past scans merged into each frame (marstrav.data.accumulate): one scan never sees the
# ground behind the rover or the first ~1.6 m ahead, which the labels cover. Measured on
# the default plains data: labelled cells holding a point 0.33 (one scan), 0.79 (3 m),
# 0.85 (4 m), no more at 5 m; behind the rover 0 -> 0.78 at 4 m.
accumulate:
  window_m: 4.0              # scans of the last 4 m driven (speed-invariant); 0: the scan alone, as before
  scan_spacing_m: 0.1        # a past scan joins after 0.1 m driven since the last: <= 41 scans at any speed
  voxel_m: 0.1               # past points fill the 0.1 m voxels the scan leaves empty, one each (the newest)
  # Metres driven on the smoothed path (labels.pose_smoothing's 2 s): on KISS-ICP's raw
  # poses 4 m of jitter-inflated path is ~1.7 m driven, and cells behind the rover
  # held a point in 18 % of frames instead of 78 %.
  odometer_bandwidth_s: 2.0
