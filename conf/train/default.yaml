# @package _global_
# Training (paper, "Training and Optimization"): Adam at 1e-4, batch 8 in the paper.
# `variant` picks the network: models.<variant> (full | no_color | no_image_encoder).
variant: full

train:
  seed: ${seed}
  optimizer:                  # called with the trainable parameters
    _target_: torch.optim.Adam
    _partial_: true
    lr: 1.0e-4                # the paper's value
  batch_size: 4               # paper: 8; 4 on the 2-core CPU default (the paper experiment sets 8)
  max_epochs: 30
  patience_epochs: 5          # early stopping on val/mae
  max_time_s: 720             # time budget per variant (null: none); the run stops cleanly
  checkpoint_every_n_steps: 50  # last.ckpt mid-epoch too, so an interrupted run resumes there
  figure_frames: 4            # validation frames in the predicted-vs-label figure
  # Per variant, named in code (params.yaml is resolved, so ${variant} here would
  # freeze one variant's paths): <models_dir>/<variant>/{checkpoints/,curves.csv,curves.json},
  # <metrics_dir>/train_<variant>.json, <figures_dir>/train_costmaps_<variant>.png.
  models_dir: ${paths.data}/models
  metrics_dir: ${paths.reports}/metrics
  figures_dir: ${paths.figures}
  augment:                    # train split only; seeded per (seed, epoch, frame)
    rotation_max_deg: 10.0    # yaw about base_link z, points and label together
    translation_max_m: 0.5    # x and y shifts
    point_noise_std_m: 0.02   # the corruption level of the noisy-input ablation
    image_noise_std: 0.02     # on pixels in [0, 1]
    image_noise_prob: 0.5     # noised images are encoded afresh; the rest use the cache
