# Water at rest in a closed box (verification scene).
tank_length: 0.6      # m
depth: 0.4            # m, water depth at rest
tank_height: 0.6      # m, side wall height
dx: 0.02
t_end: 2.0
output_interval: 0.5
# the free surface's Dirichlet value where the water ends, dx/2 beyond the surface particles
# (free_surface_pressure extrapolated; docs/pressure_field.md, "The free surface where the
# water ends"): the interior error 0.50 +- 0.29 % at dx 0.02 and 0.43 +- 0.04 % at
# dx 0.01 (zero: 2.05 +- 0.02 and 0.84 +- 0.02 %)
free_surface_pressure: extrapolated
pressure_probes: {bed_middle: [0.3, 0.01]}   # hydrostatic: rho0 g (H - 0.01) = 3826 Pa
# the surface particles' pressure gradient along their normal (surface_pressure_gradient
# normal; docs/pressure_field.md, "The surface row pairs"): with the full gradient the top
# row pairs and breaks up within 4 s at a step of 3 ms; with it the tank holds 60 s at
# the step below (16,611 steps, the largest speed 0.018-0.039 m/s after the start)
surface_pressure_gradient: normal
# the free-surface step bound stays, at 0.08 sqrt(l0/g) (0.0036 s at dx 0.02): the start
# threw particles out at 0.1 sqrt(l0/g) at dx 0.004 and at 0.16 at dx 0.01
surface_coef: 0.08
dt_max: 0.005
