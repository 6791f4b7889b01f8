# Ablation "No-Color-PointCloud": points without r, g, b; image encoder and FiLM stay.
defaults:
  - full
  - _self_

use_color: false
