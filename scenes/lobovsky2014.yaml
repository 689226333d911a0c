# Lobovsky et al. (2014), H = 300 mm: a column 2H wide and H high in a tank 1.61 m long
# (its height 0.6 m), pressure sensors on the far wall at z = 3, 15, 30, 80 mm
column_width: 0.6         # m
column_height: 0.3        # m (H)
tank_length: 1.61         # m
tank_height: 0.6          # m
gauges: [0.3, 1.0]        # x of water-level gauges [m]
front_bed_band: 3.0
dx: 0.006                 # H / 50 (100 x 50 = 5,000 fluid particles)
t_end: 1.224              # s (T = t sqrt(g/H) = 7)
output_interval: 0.02
gauge_interval: 0.0005    # s (the probes' sampling: 0.003 in T)
pressure_probes: {s1: [1.61, 0.003], s2: [1.61, 0.015], s3: [1.61, 0.03], s4: [1.61, 0.08]}
wall_segments: {far_wall: [[1.61, 0.0], [1.61, 0.6]]}
