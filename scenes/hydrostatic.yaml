# Water at rest in a closed box (verification scene).
tank_length: 0.6      # m
depth: 0.4            # m, water depth at rest
tank_height: 0.6      # m, side wall height
dx: 0.02
t_end: 2.0
output_interval: 0.5
pressure_probes: {bed_middle: [0.3, 0.01]}   # hydrostatic: rho0 g (H - 0.01) = 3826 Pa
