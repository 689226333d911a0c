# Dam break onto a dry bed over a symmetric triangular hump, open downstream end:
# Ozmen-Cagatay, Kocaman & Guzel (2014), Case A of the source paper (docs/method.md).
# x is measured from the gate (x = 0); the reservoir spans [-reservoir_length, 0].
reservoir_length: 4.65    # m
h0: 0.25                  # m, initial reservoir depth
channel_length: 8.9       # m, whole channel, reservoir included (end at x = 4.25 m)
wall_height: 0.3          # m, channel side / left wall height
hump_start: 1.5           # m downstream of the gate (x/h0 = 6)
hump_base: 1.0            # m (to x = 2.5 m, x/h0 = 10)
hump_height: 0.075        # m (crest at x = 2.0 m)
profile_T_extra: []       # extra profile times T = t sqrt(g/h0) besides the paper's eight
dx: 0.014                 # m, the paper's l0 (332 x 18 = 5,976 fluid particles)
h_over_dx: 1.2
beta: 0.97
# the bed's turbulent shear by the law of the wall (smooth bed), not the laminar no-slip of
# the paper: the reflected bore came 0.4-0.7 h0 late without it (docs/speed_accuracy_2026-12-16.md)
wall_shear: log_law
# the density error corrected through the positions, not the velocity (Hu & Adams 2007;
# docs/pressure_field.md): the pressure without eq. 17's oscillation (water below -0.1 rho0 g h0
# 0.06 % against 8.7 %), and with it the step at Courant 0.25 without the free-surface bound
# (5,280-5,306 steps against 13,630) keeps both tables under the paper's (docs/validation/
# paper_hump_position_c025.md); the paper's own scheme: density_error_correction=velocity
# courant=0.1 surface_coef=0.02 dt_max=0.002 error_cg_tol=0
density_error_correction: position
# the step: Courant 0.4, at most 0.004 s (3,253-3,278 steps against 5,280-5,306 at Courant
# 0.25 with the engine's 0.002 s cap, which set most of those steps), the error's solve to
# 1e-2 (13.6 CG iterations a step against 18.0); both tables within the spread of the
# 0.25 runs (docs/speed_accuracy_2026-12-17.md)
courant: 0.4
dt_max: 0.004
error_cg_tol: 0.01
surface_coef: 0.0
# the free surface's Dirichlet value where the water ends, dx/2 beyond the surface particles
# (free_surface_pressure extrapolated; docs/pressure_field.md, "The free surface where the
# water ends"): Table 1 6.67 +- 0.38 %, Table 2 7.61 +- 1.90 % at dx 0.014,
# 3 runs (zero: 7.94 +- 0.84, 8.18 +- 1.44)
free_surface_pressure: extrapolated
# the surface particles' pressure gradient along their normal (docs/pressure_field.md, "The
# surface row pairs"; 3 runs at dx 0.014: Table 1 7.15 +- 0.74 %, Table 2 5.89 +- 0.96 %,
# against 6.67 +- 0.38 and 7.61 +- 1.90 % with the full gradient; at dx 0.03 19.4 +- 3.4 /
# 13.0 +- 1.3 % against 22.1 +- 1.9 / 14.9 +- 2.2 %)
surface_pressure_gradient: normal
t_end: 9.5                # s (T = 59.5)
output_interval: 0.25
gauge_interval: 0.01
# pressure on the hump's upstream face (midway up) and crest, half a spacing above the bed,
# and on the reservoir's bed at the left wall
pressure_probes: {hump_face: [1.75, 0.045], hump_crest: [2.0, 0.082], reservoir_bed: [-4.64, 0.007]}
