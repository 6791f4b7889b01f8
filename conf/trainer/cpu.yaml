# Lightning Trainer on the CPU; train() adds max_steps, max_epochs, val_check_interval, callbacks, logger.
_target_: lightning.Trainer
accelerator: cpu
devices: 1
precision: 32-true
deterministic: true           # same seed, same weights
log_every_n_steps: 10         # MLflow step metrics; validation metrics at every check
num_sanity_val_steps: 0       # validation runs every train.val_every_n_steps anyway
enable_progress_bar: true
