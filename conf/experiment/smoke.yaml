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
