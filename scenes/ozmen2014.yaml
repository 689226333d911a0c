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
# the bed's shear is the engine's default law of the wall (smooth bed), not the laminar
# no-slip of the paper: the reflected bore came 0.4-0.7 h0 late with that
# (docs/notes/archive/speed_accuracy_2026-12-16.md)
t_end: 9.5                # s (T = 59.5)
output_interval: 0.25
gauge_interval: 0.01
# pressure on the hump's upstream face (midway up) and crest, half a spacing above the bed,
# and on the reservoir's bed at the left wall
pressure_probes: {hump_face: [1.75, 0.045], hump_crest: [2.0, 0.082], reservoir_bed: [-4.64, 0.007]}
