# Gently cratered plains with few rocks (like the Gusev plains).
defaults:
  - procedural
  - _self_

name: plains
rocks:
  abundance_k: 0.05
craters:
  density_per_km2: 2000.0
