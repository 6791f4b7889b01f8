# @package _global_
# What `dvc repro` runs on a 2-core CPU, sized for the whole table in about 45 minutes:
# 16 training segments and 8 test routes x 3 speeds per terrain, every third LiDAR
# frame, ResNet-18 and a 4-minute training budget per variant.
experiment_name: default
routes:
  training: {count: 16, length_min_m: 8.0, length_max_m: 15.0}
  test: {count: 8, length_min_m: 6.0, length_max_m: 10.0}
dataset:
  lidar_stride: 3
train:
  max_time_s: 240
