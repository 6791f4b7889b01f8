# L = Huber (labelled cells) + lambda_s * smoothness (paper, "Supervision and Loss Functions").
_target_: marstrav.models.loss.CostmapLoss
delta: 0.1            # not in the paper: labels are on [0, 1]; see huber_loss's docstring
lambda_s: 0.1         # the paper's value
smooth_masked: false  # true: smoothness over labelled neighbour pairs only (not the paper's)
