# IMU traversability-cost labels (paper, "Data Production"), read by
# marstrav.labels: tc.TCConfig (top level), normalize, bgk, crop.
cell_size_m: 0.2          # trajectory cell, the paper's 0.2 m x 0.2 m
eps_m: 1.0e-4             # minimum Delta s in the spatial jerk (the paper's epsilon)
weights: {w1: 1.0, w2: 1.0, w3: 1.0}   # acceleration RMS, theta_cum, jerk RMS
include_gravity: true     # |a| of the specific force as recorded (the formula as written)
# Used only with include_gravity: false, to express gravity in the IMU frame from the
# orientation: the simulator's gravity (conf/sim), pointing down. For a real rover's bags
# set the planet's, e.g. labels.gravity_world_mps2=[0,0,-3.72076].
gravity_world_mps2: [0.0, 0.0, "${marstrav.neg:${sim.gravity_mps2}}"]
diff_across_cells: false  # differences only between consecutive samples inside a cell
domain: spatial           # spatial (the paper) | time (da/dt, time-mean |w|: comparison only)
min_samples: 2            # a cell needs >= 2 samples (and one difference) to be labelled
# Readings no IMU can make are dropped and counted (n_implausible), per axis; null: no
# limit. 16 g and 2000 deg/s, the widest MEMS full-scale ranges (the default data peak
# at 94.6 m/s^2 and 2.8 rad/s): a flipped bit or a corrupt message, not terrain.
max_abs_accel_mps2: 160.0
max_abs_gyro_radps: 35.0
# IMU samples between two poses further apart than this get no position and no label
# (n_in_pose_gaps, with a warning): a straight line across an odometry dropout would
# invent the cells it crosses. KISS-ICP poses come at 10 Hz (longest gap seen 0.14 s).
max_pose_gap_s: 0.5

normalize:
  percentiles: [1.0, 99.0]  # min-max between these percentiles of training-route cells, clipped

bgk:
  radius_m: 1.0           # kernel radius r (the paper's 1.0 m)
  resolution_m: 0.05      # fine grid; the paper uses 0.01 (must divide cell_size_m)
  # Labelled where sum K exceeds this. Along a straight drive (cells every 0.2 m) the
  # support is 3.33 on the line, 1.04 at 0.4 m, 0.50 at 0.5 m, 0.18 at 0.6 m to the side;
  # an isolated cell (K(0) = 1) labels a disc of 0.32 m radius. 1.0 (the ground the wheels
  # rolled over) made the labels repeat better (label-quality cross-drive 0.58 x the
  # constant against 0.61) but the network learn worse: full-model validation MAE 0.867 x
  # the constant against 0.843 at 0.5, both at 600 steps (README, "Interpolation")
  support_threshold: 0.5

crop:
  sampling: nearest       # nearest | bilinear sampling of the fine map at BEV cell centres
  fill_value: 0.0         # label value of unlabelled BEV cells (mask false)

# Positions at IMU stamps from the poses (odometry.source): a cubic smoothing spline
# per axis with this equivalent-kernel bandwidth (s); 0 = linear between poses.
# KISS-ICP's 10 Hz poses jitter by centimetres against 3-9 cm true steps: linear
# interpolation made the training routes' paths 2.4x their true length (README, "Pose
# smoothing"). With the last-pose ICP guess (conf/odometry) the label-quality
# cross-drive ratio was 0.668 at 2 s, 0.635 at 1 s, 0.644 at 0.5 s.
pose_smoothing:
  bandwidth_s: 1.0
