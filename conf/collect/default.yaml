# Collection of the segments (marstrav.sim.collect.CollectConfig + how to run them).
n_jobs: 2                 # parallel processes on this machine
shard:                    # this run's share: routes index, index + count, ... (Hydra sweeps:
  index: 0                #   -m hydra/launcher=joblib collect.shard.index=0,1 collect.shard.count=2)
  count: 1
max_tilt_deg: 45.0        # the rover flipped
stuck_window_s: 6.0       # stuck: less progress than stuck_min_progress_m in this window
stuck_min_progress_m: 0.15
timeout_factor: 2.5       # of the time the route takes at its speed
map_margin_m: 0.5         # left the map
epoch_s: 1700000000.0     # ROS stamp of simulation time 0
compressed_images: true   # sensor_msgs/CompressedImage, as real rovers record (false: Image rgb8)
image_format: jpeg        # jpeg | png
jpeg_quality: 90
