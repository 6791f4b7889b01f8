# The paper's costmap network: PointPillars (x,y,z,r,g,b) -> ResNet + FPN -> image encoder/FiLM
# on p3, p4 -> head. Channel counts and grid shapes are derived in code.
_target_: marstrav.models.costmap_net.CostmapNet
# the image encoder is built by CostmapNet, and only when use_image_encoder is true
_recursive_: false
grid:  # the shared BEV grid (conf/bev); H', W' follow from it
  x_min_m: ${bev.x_min_m}
  x_max_m: ${bev.x_max_m}
  y_min_m: ${bev.y_min_m}
  y_max_m: ${bev.y_max_m}
  z_min_m: ${bev.z_min_m}
  z_max_m: ${bev.z_max_m}
  cell_size_m: ${bev.cell_size_m}
use_color: true
use_image_encoder: true
pillar_channels: 64          # C of the pseudo-image (PointPillars' value)
max_points_per_pillar: 32
max_pillars: 12000           # per frame; least-populated pillars dropped first
backbone_depth: 18           # CPU default; the paper uses 50
fpn_channels: 128
film_levels: [3, 4]          # FPN levels FiLM modulates (the paper: p3, p4)
film_hidden_channels: 256
head_channels: 64            # the paper's head width
# The frozen image encoder: the top-level `image_encoder` group (conf/image_encoder:
# dinov2_s14_pkg, dinov3_local, random), e.g. `image_encoder=random`.
image_encoder: ${image_encoder}
