# Data parallel over processes: every GPU of a node (num_nodes for more), or CPU
# processes with gloo (trainer.accelerator=cpu trainer.devices=2, as the test does).
_target_: lightning.Trainer
accelerator: auto
devices: auto
num_nodes: 1
strategy:
  _target_: lightning.pytorch.strategies.DDPStrategy
  process_group_backend: null # Lightning's choice: nccl on GPU, gloo on CPU
precision: 32-true
deterministic: false
sync_batchnorm: false
log_every_n_steps: 10
num_sanity_val_steps: 0
enable_progress_bar: true
