# Rockier, more cratered ground (like Jezero's crater floor), steeper relief.
defaults:
  - procedural
  - _self_

name: rocky
centre_lon_deg: 77.45
relief:
  rms_slope_deg: 3.5
rocks:
  abundance_k: 0.1
craters:
  density_per_km2: 5000.0
