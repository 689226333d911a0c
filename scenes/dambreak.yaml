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
# The hump's scheme (--set density_error_correction=position --set courant=0.4 --set dt_max=0.004
# --set error_cg_tol=0.01 --set surface_coef=0.1) gives this case a clean pressure in a quarter
# of the steps (3 runs at a/20 and a/40: no water below -0.1 rho0 g H against 52 % and 87 %;
# docs/pressure_field.md, "The dam break at the hump's step"), but it is not the default: at
# the extremes of tests/test_stability.py (beta 0.999, h/dx 1.0) it threw a particle out of
# the box (t = 0.043 and 0.094 s), where eq. 17's correction at Courant 0.1 holds.
output_interval: 0.02
gauge_interval: 0.002
# pressure on the bed at the left wall (under the column) and at the far wall (the impact)
pressure_probes: {left_wall_bed: [0.0015, 0.0015], far_wall_bed: [0.4557, 0.0015]}
