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
