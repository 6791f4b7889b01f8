# Tiny route set for the smoke experiment: short segments, two speeds.
defaults:
  - default
  - _self_

training: {count: 4, length_min_m: 3.0, length_max_m: 5.0, speeds_mps: [0.6, 0.9]}
test: {count: 8, length_min_m: 3.0, length_max_m: 4.0, speeds_mps: [0.6, 0.9]}
