# Self-affine base relief; the finished surface (craters and rocks included) is
# scaled to this RMS slope at the baseline (HiRISE landing sites: ~2-5 deg at 1 m).
_target_: marstrav.terrain.relief.FractalRelief
hurst: 0.8
rms_slope_deg: 2.5
baseline_m: 1.0
min_wavelength_m: 0.5
