# Flat dry-bed column collapse in a closed tank: Martin & Moyce (1952), height = 2 x width
# (a = 2.25 in = 0.05715 m).
column_width: 0.05715     # m (a)
column_height: 0.1143     # m (2a)
tank_length: 0.4572       # m (8a)
tank_height: 0.2286       # m (4a)
gauges: [0.1143, 0.2286]  # x of water-level gauges [m]
front_bed_band: 3.0       # the front is sought among fluid particles below this many dx
dx: 0.0028575             # a / 20
t_end: 0.2                # s (T = t sqrt(2g/a) = 3.7)
output_interval: 0.02
gauge_interval: 0.002
# pressure on the bed at the left wall (under the column) and at the far wall (the impact)
pressure_probes: {left_wall_bed: [0.0015, 0.0015], far_wall_bed: [0.4557, 0.0015]}
# the load on the far wall (force per unit width, mean pressure, impulse: wall_loads.csv)
wall_segments: {far_wall: [[0.4572, 0.0], [0.4572, 0.2286]]}
