# Lightning Trainer on the CPU; train() adds max_epochs, max_time, callbacks, logger.
_target_: lightning.Trainer
accelerator: cpu
devices: 1
precision: 32-true
deterministic: true           # same seed, same weights
log_every_n_steps: 10         # MLflow step metrics; epoch metrics are always logged
num_sanity_val_steps: 0       # validation runs after every epoch anyway
enable_progress_bar: true
