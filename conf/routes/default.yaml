# Route planner (marstrav.sim.routes): hazards, the held-out test strip, path shape,
# training segments and fixed test routes, per terrain. The paper drives 1,432
# segments over two terrains; the default experiment far fewer.
_target_: marstrav.sim.routes.RouteConfig
_convert_: all
hazards:
  _target_: marstrav.sim.hazards.HazardConfig
  max_slope_deg: 15.0       # plane fit over the footprint; crater walls exceed it
  slope_window_m: 0.8       # plane-fit window, about the rover footprint
  max_roughness_m: 0.06     # RMS residual of that plane fit
  max_step_m: 0.2           # height range in the wheel window; a 15 deg plane spans 0.11 m
  step_window_m: 0.3        # wheel-sized window for the step
  rock_clearance_m: 0.5     # gap between the rover's side and a rock body's edge
  rover_half_width_m: 0.4
  border_margin_m: 2.0      # keep off the map edge (the DTM ends there)
regions:
  _target_: marstrav.sim.routes.RegionConfig
  test_side: east           # test strip along this edge: east | west | north | south
  test_fraction: 0.25       # of the map's extent across the strip
  guard_band_m: 4.0         # no route of either kind between the strip and training ground
  val_fraction: 0.0         # >0: val segments in a strip this wide on the opposite edge (own guard band)
path:
  _target_: marstrav.sim.routes.PathConfig
  waypoint_spacing_m: 0.25
  min_turn_radius_m: 10.0   # the rover turns no tighter
  curvature_rate_per_m2: 0.3  # max change of curvature (1/m) per metre driven
  curvature_wander_per_m: 0.02 # random-walk std of curvature per sqrt(m): how much paths wind
  lookahead_m: 2.5          # free run-out checked ahead of every step
  attempts_per_route: 30    # give up when fewer than 1 in this many start poses succeeds
training:
  _target_: marstrav.sim.routes.SegmentConfig
  count: 40                 # segments kept per terrain (train + val)
  length_min_m: 8.0
  length_max_m: 25.0
  speeds_mps: [0.3, 0.6, 0.9]  # one drawn per segment, constant along it
  val_fraction: 0.2         # whole segments held out for validation
  candidate_factor: 3.0     # candidates grown per kept segment, for unit-coverage balance
test:
  _target_: marstrav.sim.routes.SegmentConfig
  count: 8                  # fixed test routes per terrain (the paper's ablation protocol)
  length_min_m: 8.0
  length_max_m: 15.0
  speeds_mps: [0.3, 0.6, 0.9]  # each test route is driven at every speed
  val_fraction: 0.0
  candidate_factor: 2.0
