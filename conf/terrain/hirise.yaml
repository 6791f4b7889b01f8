# A local HiRISE DTM: terrain=hirise terrain.path=/path/to/DTEEC_..._U01.IMG
# (optionally terrain.texture_path=..._RED_A_01_ORTHO.JP2). Set `rocks` to a rock
# config (e.g. terrain/rocks=golombek) to add rocks the 1 m DTM cannot resolve;
# `roughness` adds each unit's micro-relief below that resolution (null: none).
defaults:
  - texture: units
  - roughness: units
  - _self_

_target_: marstrav.terrain.hirise.HiriseTerrain
_convert_: all
name: hirise
path: null
seed: ${seed}
texture_path: null
crop_centre_offset_m: [0.0, 0.0]
crop_size_m: ${world.extent_m}
resolution_m: ${world.resolution_m}
max_hole_m2: 25.0
max_nodata_fraction: 0.5
# Elevations outside this range (m, against the areoid) are nodata: Mars spans -8.2 km
# (Hellas) to +21.2 km (Olympus Mons), so a 1e20 m spike is a bad value, not relief.
elevation_range_m: [-9000.0, 22000.0]
rocks: null
