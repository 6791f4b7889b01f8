# @package _global_
defaults:
  - override /routes: smoke
  - override /image_encoder: random

# Tiny: seconds to a minute per stage; the tests use it.
experiment_name: smoke
world:
  extent_m: 24.0
  resolution_m: 0.1
terrains:
  plains:
    rocks: {diameter_min_m: 0.2}
    craters: {diameter_max_m: 5.0}
  rocky:
    rocks: {diameter_min_m: 0.2}
    craters: {diameter_max_m: 5.0}
# KISS-ICP needs more than a 24 m map gives it (rays leave the map): label on the
# simulator's poses here; the default experiment uses KISS-ICP.
odometry:
  source: ground_truth
labels:
  pose_smoothing: {bandwidth_s: 0.0}   # ground-truth poses are smooth already
# A small network and a short run: the smoke pipeline checks wiring, not accuracy.
dataset:
  lidar_stride: 3
train:
  max_steps: 20
  val_every_n_steps: 10
  checkpoint_every_n_steps: 10
  lr_schedule: {warmup_steps: 5}
  batch_size: 4
model:  # every variant (conf/variants)
  pillar_channels: 16
  fpn_channels: 32
  film_hidden_channels: 32
  head_channels: 32
# a tiny random-init encoder: the smoke run checks the plumbing, not the image branch
image_encoder: {hidden_size: 64, num_hidden_layers: 2, num_attention_heads: 2, intermediate_size: 128}
# One short pair per terrain: the smoke test strip is 6 m wide and 20 m long.
navigate:
  pairs: {count_per_terrain: 1, min_distance_m: 4.0, max_distance_m: 6.0}
