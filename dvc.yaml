# Every stage reads its config from params.yaml (the composition of conf/):
# `make params` rewrites it; `dvc exp run -S key=value` composes and runs.
vars:
  - hydra: -cd . -cn params hydra.run.dir=. hydra.output_subdir=null hydra/job_logging=stdout

stages:
  terrain:
    foreach: ${terrains}
    do:
      cmd: python pipelines/terrain.py ${hydra} only=${key}
      deps:
        - pipelines/terrain.py
        - src/marstrav/__init__.py
        - src/marstrav/bev_grid.py
        - src/marstrav/config.py
        - src/marstrav/config_types.py
        - src/marstrav/configs
        - src/marstrav/errors.py
        - src/marstrav/figures.py
        - src/marstrav/io
        - src/marstrav/layout.py
        - src/marstrav/schema.py
        - src/marstrav/selection.py
        - src/marstrav/terrain
        - src/marstrav/tracking.py
      params:
        - seed
        - world
        - terrains.${key}
      outs:
        - ${paths.terrain}/${key}
        - ${paths.figures}/terrain_${key}.png:
            cache: false
        # a procedural terrain's statistics (slope, rock cover per unit): its figure's
        # numbers, not a result to compare across experiments
        - ${paths.reports}/metrics/terrain_${key}.json:
            cache: false

  terrain_report:
    cmd: python pipelines/terrain_report.py ${hydra}
    deps:
      - pipelines/terrain_report.py
      - src/marstrav/__init__.py
      - src/marstrav/bev_grid.py
      - src/marstrav/config.py
      - src/marstrav/config_types.py
      - src/marstrav/configs
      - src/marstrav/errors.py
      - src/marstrav/figures.py
      - src/marstrav/io
      - src/marstrav/layout.py
      - src/marstrav/schema.py
      - src/marstrav/selection.py
      - src/marstrav/terrain
      - ${paths.terrain}
    params:
      - terrains
    outs:
      # the terrains side by side; each terrain's own figures are its stage's metrics
      - ${paths.reports}/terrain.json:
          cache: false

  simulate:
    foreach: ${terrains}
    do:
      cmd: python pipelines/simulate.py ${hydra} only=${key}
      deps:
        - pipelines/simulate.py
        - src/marstrav/__init__.py
        - src/marstrav/bev_grid.py
        - src/marstrav/config.py
        - src/marstrav/config_types.py
        - src/marstrav/configs
        - src/marstrav/errors.py
        - src/marstrav/figures.py
        - src/marstrav/io
        - src/marstrav/layout.py
        - src/marstrav/schema.py
        - src/marstrav/selection.py
        - src/marstrav/sim
        - src/marstrav/terrain
        - src/marstrav/tracking.py
        - ${paths.terrain}/${key}
      params:
        - seed
        - sim
        - rover
        - sensors
        - routes
        - collect
        - topics
      outs:
        - ${paths.bags}/${key}
        - ${paths.figures}/routes_${key}.png:
            cache: false
        - ${paths.figures}/sim_${key}.png:
            cache: false
        # its metrics, gathered by the report stage into reports/summary.json
        - ${paths.reports}/metrics/simulate_${key}.json:
            cache: false

  odometry:
    cmd: python pipelines/odometry.py ${hydra}
    deps:
      - pipelines/odometry.py
      - src/marstrav/__init__.py
      - src/marstrav/bev_grid.py
      - src/marstrav/config.py
      - src/marstrav/config_types.py
      - src/marstrav/configs
      - src/marstrav/errors.py
      - src/marstrav/figures.py
      - src/marstrav/io
      - src/marstrav/layout.py
      - src/marstrav/odometry
      - src/marstrav/schema.py
      - src/marstrav/tracking.py
      - ${paths.bags}
    params:
      - odometry
      - topics
    outs:
      - ${paths.odometry}
      - ${paths.reports}/odometry.json:   # per bag: an output, not a metric (dvc metrics show stays short)
          cache: false
      - ${paths.figures}/odometry.png:    # per terrain, the longest bag and the worst
          cache: false
      # its metrics, gathered by the report stage into reports/summary.json
      - ${paths.reports}/metrics/odometry.json:
          cache: false

  labels:
    cmd: python pipelines/labels.py ${hydra}
    deps:
      - pipelines/labels.py
      - src/marstrav/__init__.py
      - src/marstrav/bev_grid.py
      - src/marstrav/config.py
      - src/marstrav/config_types.py
      - src/marstrav/configs
      - src/marstrav/errors.py
      - src/marstrav/figures.py
      - src/marstrav/io
      - src/marstrav/labels
      - src/marstrav/layout.py
      - src/marstrav/odometry
      - src/marstrav/schema.py
      - src/marstrav/tracking.py
      - ${paths.bags}
      - ${paths.odometry}
    params:
      - labels
      - odometry.source
      - topics
    outs:
      - ${paths.labels}
      - ${paths.reports}/labels.json:     # per bag: an output, not a metric
          cache: false
      # its metrics, gathered by the report stage into reports/summary.json
      - ${paths.reports}/metrics/labels.json:
          cache: false

  dataset:
    cmd: python pipelines/dataset.py ${hydra}
    deps:
      - pipelines/dataset.py
      - src/marstrav/__init__.py
      - src/marstrav/bev_grid.py
      - src/marstrav/config.py
      - src/marstrav/config_types.py
      - src/marstrav/configs
      - src/marstrav/data
      - src/marstrav/errors.py
      - src/marstrav/figures.py
      - src/marstrav/io
      - src/marstrav/labels
      - src/marstrav/layout.py
      - src/marstrav/odometry
      - src/marstrav/schema.py
      - src/marstrav/selection.py
      - src/marstrav/tracking.py
      - ${paths.bags}
      - ${paths.odometry}
      - ${paths.labels}
    params:
      - seed
      - dataset
      - bev
      - topics
      - labels.crop
      - odometry.source
      - odometry.base_frame
      - odometry.world_frame
    outs:
      - ${paths.dataset}
      # its metrics, gathered by the report stage into reports/summary.json
      - ${paths.reports}/metrics/dataset.json:
          cache: false

  label_quality:
    cmd: python pipelines/label_quality.py ${hydra}
    deps:
      - pipelines/label_quality.py
      - src/marstrav/__init__.py
      - src/marstrav/bev_grid.py
      - src/marstrav/config.py
      - src/marstrav/config_types.py
      - src/marstrav/configs
      - src/marstrav/errors.py
      - src/marstrav/figures.py
      - src/marstrav/io
      - src/marstrav/labels
      - src/marstrav/layout.py
      - src/marstrav/odometry
      - src/marstrav/schema.py
      - src/marstrav/sim
      - src/marstrav/terrain
      - src/marstrav/tracking.py
      - ${paths.terrain}
      - ${paths.bags}
      - ${paths.odometry}
      - ${paths.labels}
      - ${paths.reports}/metrics/dataset.json
    params:
      - seed
      - labels
      - label_quality
      - odometry.source
      - topics
      - rover.wheels        # the wheel-track features of the oracle
    outs:
      - ${paths.reports}/label_quality.json:   # every study per route: an output; the summary is the metric
          cache: false
      # its metrics, gathered by the report stage into reports/summary.json
      - ${paths.reports}/metrics/label_quality.json:
          cache: false
    plots:
      - ${paths.figures}/label_quality.png:
          cache: false

  encoder:
    cmd: python pipelines/encoder.py ${hydra}
    deps:
      - pipelines/encoder.py
      - src/marstrav/__init__.py
      - src/marstrav/bev_grid.py
      - src/marstrav/config.py
      - src/marstrav/config_types.py
      - src/marstrav/configs
      - src/marstrav/errors.py
      - src/marstrav/io
      - src/marstrav/layout.py
      - src/marstrav/models
      - src/marstrav/schema.py
      - src/marstrav/tracking.py
    params:
      - image_encoder
    outs:
      - ${paths.encoders}

  train:
    foreach: ${variants}   # conf/variants: one stage per configured variant
    do:
      cmd: python pipelines/train.py ${hydra} variant=${key}
      deps:
        - pipelines/train.py
        - src/marstrav/__init__.py
        - src/marstrav/bev_grid.py
        - src/marstrav/config.py
        - src/marstrav/config_types.py
        - src/marstrav/configs
        - src/marstrav/data
        - src/marstrav/errors.py
        - src/marstrav/figures.py
        - src/marstrav/io
        - src/marstrav/labels
        - src/marstrav/layout.py
        - src/marstrav/models
        - src/marstrav/schema.py
        - src/marstrav/tracking.py
        - src/marstrav/training
        - ${paths.dataset}
        - ${paths.encoders}
      params:
        - seed
        - bev
        - model
        - variants.${key}
        - loss
        - train
        - trainer
        - datamodule
      outs:
        - ${paths.data}/models/${key}
        - ${paths.figures}/train_costmaps_${key}.png:
            cache: false
        - ${paths.reports}/metrics/curves_${key}.csv:   # drawn by the top-level plots below
            cache: false
        # its metrics, gathered by the report stage into reports/summary.json
        - ${paths.reports}/metrics/train_${key}.json:
            cache: false

  evaluate:
    cmd: python pipelines/evaluate.py ${hydra}
    deps:
      - pipelines/evaluate.py
      - src/marstrav/__init__.py
      - src/marstrav/bev_grid.py
      - src/marstrav/config.py
      - src/marstrav/config_types.py
      - src/marstrav/configs
      - src/marstrav/data
      - src/marstrav/errors.py
      - src/marstrav/evaluation
      - src/marstrav/io
      - src/marstrav/labels
      - src/marstrav/layout.py
      - src/marstrav/models
      - src/marstrav/schema.py
      - src/marstrav/terrain
      - src/marstrav/tracking.py
      - src/marstrav/training
      - ${paths.dataset}
      - ${paths.encoders}
      - ${paths.data}/models   # every train@<variant> output
    params:
      - eval
      - model
      - variants
      - train.batch_size
    outs:
      - ${paths.data}/eval
      # per row, group and speed: the report stage's input, too wide for `dvc metrics show`
      - ${paths.reports}/metrics/ablation.json:
          cache: false
      - ${paths.reports}/metrics/evaluate.json:
          cache: false

  report:
    cmd: python pipelines/report.py ${hydra}
    deps:
      - pipelines/report.py
      - src/marstrav/__init__.py
      - src/marstrav/bev_grid.py
      - src/marstrav/config.py
      - src/marstrav/config_types.py
      - src/marstrav/configs
      - src/marstrav/data
      - src/marstrav/errors.py
      - src/marstrav/evaluation
      - src/marstrav/figures.py
      - src/marstrav/io
      - src/marstrav/labels
      - src/marstrav/layout.py
      - src/marstrav/models
      - src/marstrav/reporting
      - src/marstrav/schema.py
      - src/marstrav/training
      # every stage's metrics (ablation.json, evaluate.json and the rest) for the
      # table and reports/summary.json
      - ${paths.reports}/metrics
      - ${paths.data}/models   # curves.json and checkpoints/run.json (durations) of every variant
    params:
      - eval.findings
    outs:
      - ${paths.reports}/ablation.md:
          cache: false
      - ${paths.reports}/ablation.csv:
          cache: false
    metrics:
      # the whole run in one file: every stage's metrics and the table's headline (each
      # row's MAE, paired Delta MAE and its interval). One file keeps `dvc metrics show`
      # and `dvc exp show` to one readable row (README, "Comparing experiments")
      - ${paths.reports}/summary.json:
          cache: false
    plots:
      - ${paths.figures}/error_vs_speed.png:
          cache: false
      - ${paths.figures}/training_curves.png:
          cache: false

  # Closed loop (README, "Closed-loop navigation"): not part of `make repro`'s table;
  # `make navigate` (or `dvc repro navigate`) runs it after the models exist.
  navigate:
    cmd: python pipelines/navigate.py ${hydra}
    deps:
      - pipelines/navigate.py
      - src/marstrav/__init__.py
      - src/marstrav/bev_grid.py
      - src/marstrav/config.py
      - src/marstrav/config_types.py
      - src/marstrav/configs
      - src/marstrav/data
      - src/marstrav/errors.py
      - src/marstrav/evaluation
      - src/marstrav/figures.py
      - src/marstrav/io
      - src/marstrav/labels
      - src/marstrav/layout.py
      - src/marstrav/models
      - src/marstrav/navigate
      - src/marstrav/odometry
      - src/marstrav/predict
      - src/marstrav/schema.py
      - src/marstrav/selection.py
      - src/marstrav/sim
      - src/marstrav/terrain
      - src/marstrav/tracking.py
      - ${paths.terrain}
      - ${paths.bags}       # the route plans' test strips (routes.json)
      - ${paths.odometry}   # the poses of the oracle's training labels
      - ${paths.labels}     # the oracle's training labels and the stored normaliser
      - ${paths.dataset}    # the baselines' training split
      - ${paths.encoders}
      - ${paths.data}/models
    params:
      - navigate
      - sim
      - rover
      - sensors
      - collect
      - odometry
      - labels
      - dataset
      - bev
      - routes
      - model
      - variants
      - eval.bootstrap
      - eval.baselines
      - seed
    outs:
      - ${paths.data}/navigate
      - ${paths.reports}/navigation.md:
          cache: false
      - ${paths.reports}/navigation.csv:
          cache: false
    metrics:
      - ${paths.reports}/navigation.json:
          cache: false
    plots:
      - ${paths.figures}/navigation.png:
          cache: false

# `dvc plots show` / `dvc plots diff`: the variants' training curves, one line each, from
# the copies of data/models/<variant>/curves.csv that train writes beside its metrics.
plots:
  - validation_mae:
      title: Validation MAE by optimiser step
      template: linear
      x: step
      x_label: optimiser step
      y_label: validation MAE (normalised TC)
      y:
        reports/metrics/curves_full.csv: val_mae
        reports/metrics/curves_no_color.csv: val_mae
        reports/metrics/curves_no_image_encoder.csv: val_mae
  - train_loss:
      title: Training loss (mean since the previous check) by optimiser step
      template: linear
      x: step
      x_label: optimiser step
      y_label: Huber + smoothness loss
      y:
        reports/metrics/curves_full.csv: train_loss
        reports/metrics/curves_no_color.csv: train_loss
        reports/metrics/curves_no_image_encoder.csv: train_loss
