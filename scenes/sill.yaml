# Dam break over a symmetric triangular bottom sill in a flume closed at both ends, with a
# pool of water at rest downstream of the sill (scenes/data/sill_test_geometry.csv).
# x is measured from the upstream end wall.
flume_length: 38.0        # m
gate_x: 15.5              # m, the gate (removed at t = 0); the reservoir is 0 < x < gate_x
reservoir_depth: 0.75     # m
sill_toe: 25.5            # m, upstream toe of the sill
sill_base: 6.0            # m (crest at 28.5 m, downstream toe at 31.5 m)
sill_height: 0.4          # m
pool_level: 0.15          # m, still-water level of the downstream pool (0: dry bed)
wall_height: 1.0          # m, height of both end walls
gauges: [19.5, 25.5, 28.5, 35.5]   # G4, G10, G13, G20 (named G<round(x - gate_x)>)
arrival_threshold: 0.02   # m above the initial depth: the front has arrived at a gauge
settle_time: 3.0          # s: the pool relaxed to rest (damped, reservoir held out) before t = 0
dx: 0.025                 # 30 x 620 = 18,600 reservoir particles
t_end: 40.0
output_interval: 0.5
gauge_interval: 0.02
# the flume's bed friction (docs/validation/sill.md) is the engine's default law of the wall
# (smooth), whose shear on water that moves as a plug over the bed (no turbulence closure:
# the first particle moves at about the depth mean) is that of Manning's n = 0.010-0.013
# s m^-1/3 at these depths, speeds and spacings, the n = 0.0125 that the data's source gives
# the flume; the rough law (ks = 1.1 mm for n = 0.0125 by Strickler) gives such a plug
# 1.7-2.5 times that shear
# pressure on the sill's upstream face (midway up) and at the foot of the downstream end wall
pressure_probes: {sill_face: [27.0, 0.215], end_wall: [37.98, 0.02]}
