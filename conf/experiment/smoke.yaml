# @package _global_
defaults:
  - override /routes: smoke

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
