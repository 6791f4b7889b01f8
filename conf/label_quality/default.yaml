# reports/label_quality.json (marstrav.labels.quality_stage). `default` is always the
# labels of the labels stage; each variant relabels the same bags in memory with other
# poses (source: kiss_icp | ground_truth) or pose smoothing (bandwidth_s, 0 = linear).
variants:
  kiss_icp_linear: {source: kiss_icp, bandwidth_s: 0.0}     # the poses as KISS-ICP gives them
  kiss_icp_smooth_2s: {source: kiss_icp, bandwidth_s: 2.0}  # the smoothing chosen before the last-pose guess
  ground_truth: {source: ground_truth, bandwidth_s: 0.0}    # the simulator's (diagnostic only)
# What labels worth learning from look like (issue "The table must mean something").
targets:
  cross_drive_to_constant_max: 0.6   # cross_drive_mae <= 0.6 constant_mae
  curvature_spearman_abs_max: 0.25   # |curvature_spearman| <= 0.25
  oracle_to_constant_max: 0.8        # oracle_mae <= 0.8 oracle_constant_mae
  observed_fraction_min: 0.8         # labelled BEV cells holding an input point
