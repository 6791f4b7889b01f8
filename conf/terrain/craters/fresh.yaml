# Fresh simple craters, N(>D) = density (D / diameter_min)^-b per km^2;
# depth 0.196 D^1.01, rim 0.036 D^1.01, ejecta ~ (r/R)^-3 (see terrain/craters.py).
_target_: marstrav.terrain.craters.CraterField
density_per_km2: 3000.0
diameter_min_m: 1.0
diameter_max_m: 20.0
cumulative_exponent: 2.0
ejecta_extent_radii: 3.0
