# @package _global_
# The paper's scale (for a GPU): larger terrains, finer grid, paper-size sensors and
# network (ResNet-50, DINOv3 ViT-S/16 weights from a local path).
experiment_name: paper
world:
  extent_m: 200.0
  resolution_m: 0.025
