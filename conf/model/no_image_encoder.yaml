# Ablation "No-Image-Encoder": no DINOv3 and no FiLM; raw colours stay on the points.
defaults:
  - full
  - _self_

use_image_encoder: false
image_encoder: null          # none is built; the encoder choice does not touch this variant
