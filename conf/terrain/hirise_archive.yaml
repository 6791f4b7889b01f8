# A HiRISE DTM from the PDS archive by product ID (needs network; cached):
# terrain=hirise_archive terrain.product_id=DTEEC_048842_1985_048908_1985_U01
defaults:
  - hirise
  - _self_

_target_: marstrav.terrain.hirise.HiriseArchiveTerrain
name: jezero
product_id: DTEEC_048842_1985_048908_1985_U01
base_url: https://www.uahirise.org
cache_dir: ${paths.cache}/hirise
sha256: null
