paths:
  data: data
  terrain: data/terrain
  reports: reports
  figures: reports/figures
  benchmarks: reports/benchmarks
  cache: data/cache
tracking:
  uri: sqlite:///mlflow.db
  artifact_root: mlartifacts
  experiment: marstrav
bev:
  x_min_m: -2.0
  x_max_m: 18.0
  y_min_m: -10.0
  y_max_m: 10.0
  z_min_m: -3.0
  z_max_m: 3.0
  cell_size_m: 0.2
topics:
  _target_: marstrav.io.bags.Topics
  lidar: /livox/lidar
  camera: /camera/color/image_raw
  camera_info: /camera/color/camera_info
  imu: /imu/data
  odometry: /ground_truth/odom
  tf_static: /tf_static
routes:
  _target_: marstrav.sim.routes.RouteConfig
  _convert_: all
  hazards:
    _target_: marstrav.sim.hazards.HazardConfig
    max_slope_deg: 15.0
    slope_window_m: 0.8
    max_roughness_m: 0.06
    max_step_m: 0.2
    step_window_m: 0.3
    rock_clearance_m: 0.5
    rover_half_width_m: 0.4
    border_margin_m: 2.0
  regions:
    _target_: marstrav.sim.routes.RegionConfig
    test_side: east
    test_fraction: 0.25
    guard_band_m: 4.0
  path:
    _target_: marstrav.sim.routes.PathConfig
    waypoint_spacing_m: 0.25
    min_turn_radius_m: 2.5
    curvature_rate_per_m2: 0.3
    curvature_wander_per_m: 0.1
    lookahead_m: 2.5
    attempts_per_route: 30
  training:
    _target_: marstrav.sim.routes.SegmentConfig
    count: 40
    length_min_m: 8.0
    length_max_m: 25.0
    speeds_mps:
    - 0.3
    - 0.6
    - 0.9
    val_fraction: 0.2
    candidate_factor: 3.0
  test:
    _target_: marstrav.sim.routes.SegmentConfig
    count: 8
    length_min_m: 8.0
    length_max_m: 15.0
    speeds_mps:
    - 0.3
    - 0.6
    - 0.9
    val_fraction: 0.0
    candidate_factor: 2.0
odometry:
  source: kiss_icp
  max_range_m: 40.0
  min_range_m: 0.5
  voxel_size_m: null
  deskew: true
  max_threads: 0
  gravity_init_s: 0.5
  min_frames: 2
  base_frame: base_link
  lidar_frame: lidar_link
  imu_frame: imu_link
  world_frame: odom
  metrics:
    segment_length_m: 10.0
    min_distance_m: 0.1
labels:
  cell_size_m: 0.2
  eps_m: 0.0001
  weights:
    w1: 1.0
    w2: 1.0
    w3: 1.0
  include_gravity: true
  gravity_world_mps2:
  - 0.0
  - 0.0
  - -3.72076
  diff_across_cells: false
  domain: spatial
  min_samples: 2
  normalize:
    percentiles:
    - 1.0
    - 99.0
  bgk:
    radius_m: 1.0
    resolution_m: 0.05
    support_threshold: 0.5
  crop:
    sampling: nearest
    fill_value: 0.0
model:
  _target_: marstrav.models.costmap_net.CostmapNet
  grid:
    x_min_m: -2.0
    x_max_m: 18.0
    y_min_m: -10.0
    y_max_m: 10.0
    z_min_m: -3.0
    z_max_m: 3.0
    cell_size_m: 0.2
  use_color: true
  use_image_encoder: true
  pillar_channels: 64
  max_points_per_pillar: 32
  max_pillars: 12000
  backbone_depth: 18
  fpn_channels: 128
  film_levels:
  - 3
  - 4
  film_hidden_channels: 256
  head_channels: 64
  image_encoder:
    weights_path: null
    hidden_size: 384
    num_hidden_layers: 12
    num_attention_heads: 6
    intermediate_size: 1536
    patch_size: 16
    num_register_tokens: 4
    image_size_px: 224
    seed: 0
loss:
  _target_: marstrav.models.loss.CostmapLoss
  delta: 0.1
  lambda_s: 0.1
  smooth_masked: false
eval:
  corruptions:
    occlusion_fraction: 0.25
    occlusion_fill: zero
    occlusion_rect_area_range:
    - 0.02
    - 0.08
    occlusion_aspect_range:
    - 0.5
    - 2.0
    sparse_keep_fraction: 0.7
    image_noise_sigma: 0.05
    point_noise_sigma_m: 0.02
  seed: 0
  bootstrap:
    n_boot: 1000
    alpha: 0.05
    seed: 0
    resample_by: base_route_id
  findings:
    negligible_delta_mae: 0.002
    moderate_max_delta_mae: 0.02
  baselines:
    geometric:
      plane_ridge_m2: 0.001
terrains:
  plains:
    relief:
      _target_: marstrav.terrain.relief.FractalRelief
      hurst: 0.8
      rms_slope_deg: 2.5
      baseline_m: 1.0
      min_wavelength_m: 0.5
    craters:
      _target_: marstrav.terrain.craters.CraterField
      density_per_km2: 2000.0
      diameter_min_m: 1.0
      diameter_max_m: 20.0
      cumulative_exponent: 2.0
      ejecta_extent_radii: 3.0
    rocks:
      _target_: marstrav.terrain.rocks.RockField
      abundance_k: 0.05
      diameter_min_m: 0.1
      diameter_max_m: 2.5
      height_ratio: 0.5
      body_diameter_min_m: 0.6
    texture:
      _target_: marstrav.terrain.texture.TerrainTexture
      sand_fraction: 0.15
      bedrock_fraction: 0.15
      patch_scale_m: 4.0
      grain: 12.0
      colours:
        bedrock:
        - 196
        - 150
        - 112
        regolith:
        - 178
        - 112
        - 74
        sand:
        - 112
        - 72
        - 52
        rock:
        - 88
        - 70
        - 60
    _target_: marstrav.terrain.synthetic.ProceduralTerrain
    _convert_: all
    name: plains
    seed: 0
    extent_m: 80.0
    resolution_m: 0.05
    centre_lon_deg: 77.5
    centre_lat_deg: 18.4
  rocky:
    relief:
      _target_: marstrav.terrain.relief.FractalRelief
      hurst: 0.8
      rms_slope_deg: 3.5
      baseline_m: 1.0
      min_wavelength_m: 0.5
    craters:
      _target_: marstrav.terrain.craters.CraterField
      density_per_km2: 5000.0
      diameter_min_m: 1.0
      diameter_max_m: 20.0
      cumulative_exponent: 2.0
      ejecta_extent_radii: 3.0
    rocks:
      _target_: marstrav.terrain.rocks.RockField
      abundance_k: 0.1
      diameter_min_m: 0.1
      diameter_max_m: 2.5
      height_ratio: 0.5
      body_diameter_min_m: 0.6
    texture:
      _target_: marstrav.terrain.texture.TerrainTexture
      sand_fraction: 0.15
      bedrock_fraction: 0.15
      patch_scale_m: 4.0
      grain: 12.0
      colours:
        bedrock:
        - 196
        - 150
        - 112
        regolith:
        - 178
        - 112
        - 74
        sand:
        - 112
        - 72
        - 52
        rock:
        - 88
        - 70
        - 60
    _target_: marstrav.terrain.synthetic.ProceduralTerrain
    _convert_: all
    name: rocky
    seed: 0
    extent_m: 80.0
    resolution_m: 0.05
    centre_lon_deg: 77.45
    centre_lat_deg: 18.4
seed: 0
experiment_name: default
only: null
world:
  extent_m: 80.0
  resolution_m: 0.05
