# Micro-relief per terrain unit (marstrav.terrain.roughness.UnitRoughness), below the
# 1 m a HiRISE DTM resolves: grit and fractures on bedrock, less on regolith, none on
# sand, at the DTM's own resolution (sigma 0.025 m: nearly white at 0.05 m cells).
# Measured on a flat strip with the default rover (python benchmarks/choices/unit_roughness.py
# --correlation-m 0.025 --rms-cm 0 0.4 1.5): per-cell spatial-jerk RMS (sd) at 0 / 0.4 /
# 1.5 cm RMS: 179 (2) / 636 (251) / 1,984 (777) at 0.3 m/s, 302 (8) / 1,024 (250) /
# 1,998 (557) at 0.6 m/s, 361 (36) / 1,143 (241) / 1,993 (432) at 0.9 m/s. Smoother,
# wider bumps (sigma 0.1 m, 3 cm) cost as much on average but scattered 2-3x more
# from cell to cell (1,187 sd 1,025 at 0.9 m/s), and the input probe
# (benchmarks/choices/input_probe.py, validation routes) stayed above 1.
_target_: marstrav.terrain.roughness.UnitRoughness
rms_m: {bedrock: 0.015, regolith: 0.004, sand: 0.0, rock: 0.01}
correlation_m: 0.025
blend_m: 0.2
