# One GPU. bf16 autocast (Ampere and newer); set precision: 32-true for bit-for-bit runs.
_target_: lightning.Trainer
accelerator: gpu
devices: 1
precision: bf16-mixed
deterministic: false          # CUDA scatter/atomics: close, not bit-identical
benchmark: true
log_every_n_steps: 10
num_sanity_val_steps: 0
enable_progress_bar: true
