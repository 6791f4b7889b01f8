# Micro-relief per terrain unit (marstrav.terrain.roughness.UnitRoughness), below the
# 1 m a HiRISE DTM resolves: fractured bedrock rough, regolith less, sand smooth.
# Measured on a flat strip with the default rover (python benchmarks/choices/unit_roughness.py):
# per-cell spatial-jerk RMS 302 / 425 / 664 at 0 / 1 / 2 cm RMS and 0.6 m/s
# (179 / 238 / 561 / 729 at 0.3 m/s, 0 / 1 / 2 / 3 cm).
_target_: marstrav.terrain.roughness.UnitRoughness
rms_m: {bedrock: 0.03, regolith: 0.01, sand: 0.0, rock: 0.02}
correlation_m: 0.1
blend_m: 0.2
