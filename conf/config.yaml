# The composition root. `params.yaml` is this file composed (make params, or
# `dvc exp run -S key=value`); experiments override only what differs.
defaults:
  # the schema (marstrav.schema): composition refuses unknown keys and wrong types
  - marstrav_schema
  - paths: default
  - tracking: mlflow
  - bev: default
  - topics: default
  - sim: default
  - rover: default
  - sensors: default
  - routes: default
  - collect: default
  - odometry: default
  - labels: default
  - label_quality: default
  - dataset: default
  - image_encoder: dinov2_s14_pkg
  - model: default
  - variants: default
  - train: default
  - trainer: cpu
  - datamodule: default
  - loss: default
  - eval: default
  - navigate: default
  - terrain@terrains.plains: plains
  - terrain@terrains.rocky: rocky
  - terrain: null  # choose one on the command line: terrain=hirise terrain.path=FILE
  - _self_
  - experiment: default
  - override hydra/job_logging: stdout

seed: 0
experiment_name: ???
# Restrict a per-item stage to one item, e.g. one terrain (DVC's foreach passes it).
only: null

# Size of each terrain (crop size for HiRISE) and the simulator's grid resolution.
world:
  extent_m: 80.0
  resolution_m: 0.05

hydra:
  job:
    chdir: false
  run:
    dir: .
  output_subdir: null
  sweep:
    dir: multirun/${now:%Y-%m-%d_%H-%M-%S}
