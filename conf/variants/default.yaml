# The paper's ablation variants, each a delta over the one architecture in `model`
# (conf/model): `marstrav.models.variants.variant_config` merges them. A change to
# `model` (e.g. `dvc exp run -S model.backbone_depth=34`) reaches every variant; DVC's
# `train` stage runs once per entry here.
full: {}
# "No-Color-PointCloud": points without r, g, b; image encoder and FiLM stay.
no_color:
  use_color: false
# "No-Image-Encoder": no image encoder and no FiLM; raw colours stay on the points.
no_image_encoder:
  use_image_encoder: false
  image_encoder: null          # none is built; the encoder choice does not touch this variant
