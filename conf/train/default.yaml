# @package _global_
# Training (paper, "Training and Optimization"): Adam at 1e-4, batch 8 in the paper; here
# 1e-4 is the peak of a warm-up + cosine schedule over a budget of optimiser steps.
# `variant` picks the network: `model` with the delta `variants.<variant>` (conf/variants).
variant: full

train:
  seed: ${seed}
  num_threads: 2              # torch CPU threads (intra- and inter-op); fixes the bits of CPU runs. null: torch's choice
  optimizer:                  # called with the trainable parameters
    _target_: torch.optim.Adam
    _partial_: true
    lr: 1.0e-4                # the peak lr (after warm-up); the paper's value
    fused: true               # one kernel for the whole update: 5-8x faster step on the CPU, same Adam
  lr_schedule:                # called with the optimizer and total_steps = max_steps; stepped every step
    _target_: marstrav.training.warmup_cosine
    _partial_: true
    warmup_steps: 100         # linear ramp to the peak lr
    final_lr_ratio: 0.0       # cosine decay to this fraction of the peak at max_steps
  batch_size: 4               # paper: 8; 4 on the 2-core CPU default (the paper experiment sets 8)
  max_steps: 1500             # the budget, in optimiser steps, the same for every variant
  max_epochs: null            # optional upper bound; null: max_steps alone
  val_every_n_steps: 100      # validation checks (curves.json rows, best.ckpt by val/mae); the last step always
  patience_checks: null       # early stopping after this many checks without a better val/mae; null: none
  checkpoint_every_n_steps: 50  # last.ckpt between checks too, so an interrupted run resumes there
  weight_averaging: null      # {decay, start_step}: validate, keep (best.ckpt) and evaluate an exponential
                              # moving average of the weights from start_step on; null: the trained weights
  figure_frames: 4            # validation frames in the predicted-vs-label figure
  # Where it writes is `marstrav.layout` (conf/paths): data/models/<variant>/{checkpoints/,
  # curves.csv,curves.json}, reports/metrics/train_<variant>.json, reports/figures/
  # train_costmaps_<variant>.png; a `-m` sweep job writes them under its own job folder.
  augment:                    # train split only; seeded per (seed, epoch, frame)
    rotation_max_deg: 10.0    # yaw about base_link z, points and label together
    translation_max_m: 0.5    # x and y shifts
    point_noise_std_m: 0.02   # the corruption level of the noisy-input ablation
    image_noise_std: 0.02     # on pixels in [0, 1]
    image_noise_prob: 0.5     # noised images are encoded afresh; the rest use the cache
