# Golombek-Rapp rocks: F_k(D) = k exp(-q(k) D), q = 1.79 + 0.152/k; heights D/2.
# Rocks below body_diameter_min_m are baked into the DTM; larger ones are bodies.
_target_: marstrav.terrain.rocks.RockField
abundance_k: 0.07
diameter_min_m: 0.1
diameter_max_m: 2.5
height_ratio: 0.5
body_diameter_min_m: 0.6
