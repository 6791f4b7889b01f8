# The closed-loop comparison for a bigger machine: `dvc exp run -S navigate=large` (or
# `python pipelines/navigate.py navigate=large`): 12 pairs per terrain and every trained
# variant. About 6x the default's drives; run it with collect.n_jobs set to the cores.
defaults:
  - default
  - _self_
pairs:
  count_per_terrain: 12
sources: [constant, oracle, geometric, full, no_color, no_image_encoder]
