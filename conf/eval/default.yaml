# Evaluation (paper, "Ablation Study"), read by marstrav.evaluation and marstrav.reporting:
# corruptions -> corruptions.Corruption, bootstrap -> metrics.BootstrapConfig,
# findings -> reporting.findings.FindingsConfig, baselines.geometric -> baselines.GeometricCostmap.
# torch_threads -> stage.set_torch_threads.
corruptions:                        # test-time rows; they run the full model's weights
  occlusion_fraction: 0.25          # share of each image's pixels masked, exact to the pixel
  occlusion_fill: zero              # zero (black) | mean (the image's mean colour per channel)
  occlusion_rect_area_range: [0.02, 0.08]  # one rectangle's share of the image
  occlusion_aspect_range: [0.5, 2.0]       # rectangle height / width, log-uniform
  sparse_keep_fraction: 0.7         # the paper drops 30 % of the points
  image_noise_sigma: 0.05           # on pixels in [0, 1], then clipped
  point_noise_sigma_m: 0.02         # on x, y, z of every valid point
seed: ${seed}                       # corruption draws
torch_threads: null                 # intra-op threads; null: torch's default (one per core). Outputs
                                    # are bit-identical only at the same count (GEMM/conv blocking)

bootstrap:                          # intervals over test routes
  n_boot: 1000
  alpha: 0.05                       # 95 % percentile intervals
  seed: ${seed}
  resample_by: base_route_id        # one unit per route, all its speeds together

findings:                           # thresholds on ΔMAE ([0, 1] TC scale)
  negligible_delta_mae: 0.002       # below this |ΔMAE|: "occlusion barely matters", "colour/image branch add little"
  moderate_max_delta_mae: 0.02      # "noise hurts moderately": significant and at most this

baselines:
  geometric:
    plane_ridge_m2: 1.0e-3          # ridge on the plane's slope: 0 instead of undefined for collinear points
