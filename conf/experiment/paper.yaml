# @package _global_
# The paper's scale, for a GPU machine: 1,432 segments over two terrains, a MID-360 at
# 200,000 points/s, a 1280 x 720 camera at 30 Hz, labels interpolated at 0.01 m,
# ResNet-50 + FPN, DINOv3 ViT-S/16 with pretrained weights (required: pass
# a Hugging Face folder at data/weights/dinov3-vits16, or set image_encoder.weights_path),
# Adam at 1e-4 with batch size 8 on one GPU.
defaults:
  - override /trainer: gpu
  - override /image_encoder: dinov3_local  # weights at data/weights/dinov3-vits16, 224 px

experiment_name: paper
world:
  extent_m: 100.0       # a 0.05 m ray mesh of 200 m would not fit in memory (see README)
  resolution_m: 0.05
routes:
  training: {count: 716}
sensors:
  lidar: {points_per_s: 200000.0}
  camera: {width_px: 1280, height_px: 720, rate_hz: 30.0}
sim:
  visual: {near_stride: 1}
labels:
  bgk: {resolution_m: 0.01}
bev:
  cell_size_m: 0.1
dataset:
  lidar_stride: 1
  image_hw: [720, 1280]
train:
  batch_size: 8
  max_steps: 100000           # 800k samples at batch 8
  val_every_n_steps: 2000     # 50 checks
  patience_checks: 10         # stop after 20k steps without a better val/mae
  checkpoint_every_n_steps: 500
  lr_schedule: {warmup_steps: 2000}
model:  # every variant (conf/variants): the paper's ResNet-50 and 256-channel FPN
  backbone_depth: 50
  fpn_channels: 256
