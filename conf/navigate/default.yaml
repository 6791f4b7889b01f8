# Closed-loop navigation (issue #15), read by marstrav.navigate: local_map ->
# local_map.LocalCostMap, planner -> planner.plan_on_map; the rest by the drive loop.
local_map:
  side_m: 30.0          # 15 m each way from the rover: most of the BEV footprint (18 m ahead, conf/bev);
                        # a goal of a 10-25 m pair beyond it is projected to the map's edge (planner)
  cell_size_m: 0.2      # the BEV grid's cell (conf/bev): the map neither coarsens the costmap nor invents detail
  fusion: mean          # latest | mean; mean damps one frame's noisy prediction, latest follows a change at once
planner:
  alpha: 4.0            # a cell of cost 1 costs 5x its length: a detour up to 5x the crossing beats
                        # driving straight over it; 0 would be the shortest path (the constant source)
  unknown_cost: 0.5     # never-seen ground: the middle of the [0, 1] scale, neither free nor avoided at all costs
pairs:
  count_per_terrain: 4  # start-goal pairs in each terrain's test strip (never in training ground)
  min_distance_m: 10.0  # the issue's 10-25 m
  max_distance_m: 25.0
# each source drives every pair; constant is the reference (the shortest path); a
# variant's name (conf/variants) plans on that trained model
sources: [constant, oracle, geometric, full]
replan_hz: 2.0
keep_plan_margin: 0.1   # a new plan replaces the one being followed only when it is >10 % cheaper on the
                        # updated map: every switch turns a skid-steer rover, and its IMU cost measures turning          # the issue's default-experiment rate: a new plan every 0.3 m at speed_mps
goal_tolerance_m: 0.5   # the issue's success criterion: the goal within 0.5 m
speed_mps: 0.6          # the middle of the collection speeds (conf/routes), the controller's own (conf/rover)
