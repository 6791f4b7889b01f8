# @package _global_
# What `dvc repro` runs on a 2-core CPU, sized for the whole table in under 45 minutes
# (install included): 16 training segments and 8 test routes x 3 speeds per terrain,
# every fifth LiDAR frame (2 Hz, 0.15-0.45 m apart at 0.3-0.9 m/s), ResNet-18 and a
# 200 s training budget per variant.
experiment_name: default
routes:
  training: {count: 16, length_min_m: 8.0, length_max_m: 15.0}
  test: {count: 8, length_min_m: 6.0, length_max_m: 10.0}
dataset:
  lidar_stride: 5
train:
  max_time_s: 200
