scene: sill
scene_source: sill
settings:
  dx: 0.025
  h_over_dx: 1.2
  dt: null
  courant: 0.4
  viscous_coef: 0.1
  dt_max: 0.004
  surface_coef: 0.0
  cg_tol: 0.0001
  cg_max_iter: 2000
  error_cg_tol: 0.01
  beta: 0.97
  fs_position_divergence: null
  density_relaxation: 1.0
  pressure_gradient: hybrid
  ppe_source: density
  near_surface_expansion: 0.0
  density_error_correction: position
  free_surface_pressure: zero
  negative_pressure: keep
  position_update: trapezoid
  nu: 1.0e-06
  turbulence: none
  smagorinsky_cs: 0.12
  wall_shear: no_slip
  wall_roughness: 0.0
  t_end: 40.0
  output_interval: 0.5
  gauge_interval: 0.02
  log_every: 1
  precision: f64
  n_dummy: 2
  max_neighbours: 64
  wall_contact: 0.75
  position_correction_limit: 0.1
  wall_hydrostatic_flux: false
  corrected_gradient_walls: all
  free_surface_mirror: false
  ppe_surface_density: summation
  free_surface_velocity: own
  cg_preconditioner: multigrid
  ppe_operator: stored
  shifting: 0.0
  checkpoint_wall_s: 300.0
  fixed_dt_check: cut
  checkpoint_interval: null
  pressure_probes:
    sill_face:
    - 27.0
    - 0.215
    end_wall:
    - 37.98
    - 0.02
  pressure_colour: symmetric
  pressure_colour_max: null
  perturbation: 0.0
  seed: 0
  flume_length: 38.0
  gate_x: 15.5
  reservoir_depth: 0.75
  sill_toe: 25.5
  sill_base: 6.0
  sill_height: 0.4
  pool_level: 0.15
  wall_height: 1.0
  gauges:
  - 19.5
  - 25.5
  - 28.5
  - 35.5
  arrival_threshold: 0.02
  settle_time: 1.0
taichi_version: 1.7.4
arch: cpu
git_revision: 60cd8c3
command: /work/sillrun/app/cli.py run sill --threads 2 --set density_error_correction=position
  --set courant=0.4 --set dt_max=0.004 --set error_cg_tol=0.01 --set surface_coef=0
  --out /tmp/sill025 --quiet
particles:
  fluid: 20295
  wall: 1605
  dummy: 3226
settling:
  duration_s: 1.0
  steps: 250
  last_max_speed: 0.15111395867530866
  wall_s: 43.821757937002985
