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
