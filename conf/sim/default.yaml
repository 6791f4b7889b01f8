# MuJoCo world built from a terrain product (marstrav.sim.world.WorldConfig).
# Mars standard gravity 3.72076 m/s^2, the value the labels stage subtracts.
timestep_s: 0.005
gravity_mps2: 3.72076
integrator: implicitfast  # velocity actuators on light wheels need implicit damping
contact_stride: 1  # >1 decimates the contact hfield (faster, loses baked rocks)
hfield_base_m: 1.0
rock_cell_m: 40.0  # one static body of rocks per cell: rays skip far cells (measured best of 10-1000 m)
contact:  # ground and rocks; MuJoCo uses the larger friction of the two geoms
  friction: [1.0, 0.005, 0.0001]
  solref: [0.01, 1.0]
  solimp: [0.95, 0.99, 0.001, 0.5, 2.0]
visual:  # what the camera renders: a fine ground patch ahead of it, a coarse one beyond
  near_size_m: 10.0
  near_lead_m: 4.0
  near_stride: 2  # 1 at paper scale (every DTM vertex)
  far_stride: 16
  far_drop_m: 0.02
  recentre_m: 3.0
  camera_near_m: 0.05
  sun_azimuth_deg: 135.0
  sun_elevation_deg: 35.0
  sun_diffuse: [0.9, 0.85, 0.8]
  ambient: [0.35, 0.3, 0.28]
  sky_zenith_rgb: [0.45, 0.35, 0.3]
  sky_horizon_rgb: [0.85, 0.68, 0.5]
  sphere_slices: 12
