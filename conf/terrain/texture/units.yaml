# Terrain units and their colours (RGB 0-255) and grain (brightness noise, 0-255).
_target_: marstrav.terrain.texture.TerrainTexture
sand_fraction: 0.2
bedrock_fraction: 0.25   # rough ground (conf/terrain/roughness) on a quarter of the map
patch_scale_m: 6.0
grain: 12.0
colours:
  bedrock: [196, 150, 112]
  regolith: [178, 112, 74]
  sand: [112, 72, 52]
  rock: [88, 70, 60]
