# Ego-frame BEV grid in base_link (REP 103: x forward, y left, z up), shared by the
# labels (BEV crops), the dataset and the network (pillar grid). Shapes are derived
# in code from these four numbers, never written twice.
x_min_m: -2.0
x_max_m: 18.0
y_min_m: -10.0
y_max_m: 10.0
z_min_m: -3.0
z_max_m: 3.0
cell_size_m: 0.2
