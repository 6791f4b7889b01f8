# Procedural Mars terrain (offline default), written through the same GeoTIFF path
# as HiRISE data. Size and resolution come from the experiment's `world` node.
defaults:
  - relief: fractal
  - craters: fresh
  - rocks: golombek
  - texture: units
  - roughness: units
  - _self_

_target_: marstrav.terrain.synthetic.ProceduralTerrain
_convert_: all
name: procedural
seed: ${seed}
extent_m: ${world.extent_m}
resolution_m: ${world.resolution_m}
centre_lon_deg: 77.5
centre_lat_deg: 18.4
