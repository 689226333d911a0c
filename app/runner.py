"""Run a scene headless into an output folder (the contract of the engine issue)."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time

import numpy as np

from app.gauges import surface_elevation
from app.output import CsvStream, read_csv, snapshot_arrays, write_json, write_npz, write_yaml
from app.simulation import BlowUp, IterationInterval, Simulation, TimeInterval
from scenes.base import SOLVER_KEYS

LOG_COLUMNS = ["step", "t", "dt", "cg_iterations", "cg_residual", "cg_converged", "n_fluid",
               "n_free_surface", "max_speed", "kinetic_energy", "wall_s", "removed", "removed_mass"]
INCOMPLETE = "INCOMPLETE"


class RunData:
    """What a finished (or failed) run left in its folder, read back for metrics/reports."""

    def __init__(self, run_dir: str, final_state: dict | None = None):
        self.dir = run_dir
        self.log = read_csv(os.path.join(run_dir, "log.csv"))
        g = os.path.join(run_dir, "gauges.csv")
        self.gauges = read_csv(g) if os.path.exists(g) else None
        p = os.path.join(run_dir, "probes.csv")
        self.probes = read_csv(p) if os.path.exists(p) else None
        self.final_state = final_state
        if final_state is None:
            fin = os.path.join(run_dir, "final.npz")
            snaps = self.snapshot_files()
            if os.path.exists(fin):
                self.final_state = load_snapshot(fin)
            elif snaps:
                self.final_state = load_snapshot(snaps[-1])
        with open(os.path.join(run_dir, "config.yaml")) as f:
            import yaml
            self.config = yaml.safe_load(f)

    def snapshot_files(self):
        d = os.path.join(self.dir, "snapshots")
        return sorted(os.path.join(d, f) for f in os.listdir(d) if f.endswith(".npz")) \
            if os.path.isdir(d) else []


def load_snapshot(path: str) -> dict:
    z = np.load(path)
    return dict(t=float(z["t"]), x=np.column_stack([z["x"], z["y"]]),
                v=np.column_stack([z["u"], z["v"]]), p=z["p"], rho=z["rho"],
                kind=z["kind"].astype(np.int32), free_surface=z["free_surface"].astype(np.int32),
                alive=z["alive"].astype(np.int32))


def git_revision() -> str:
    try:
        here = os.path.dirname(os.path.abspath(__file__))
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=here,
                              capture_output=True, text=True, timeout=5).stdout.strip() or "unknown"
    except Exception:
        return "unknown"


def make_solver(scene, s: dict, arch: str = "cpu", threads: int | None = None, debug=False):
    """Build the particle set, start Taichi and create the solver."""
    from kernels.runtime import init_taichi
    ps = scene.create_particles(s)
    used = init_taichi(arch=arch, precision=s["precision"], debug=debug, threads=threads)
    from kernels.solver import ISPHSolver, SolverParams
    prm = SolverParams(**{k: s[k] for k in SOLVER_KEYS})
    return ISPHSolver(ps, prm), ps, used


class Progress:
    """A progress line: simulated time, wall time, ETA, dt, CG iterations.
    On a terminal it redraws one line; otherwise it prints a line every `every_s` seconds."""

    def __init__(self, t_end, stream=None, every_s=10.0, quiet=False):
        self.t_end, self.stream = t_end, stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.every_s = 0.5 if self.tty else every_s
        self.last = -1e9
        self.quiet = quiet

    def __call__(self, sim, force=False):
        if self.quiet:
            return
        now = time.perf_counter()
        if not force and now - self.last < self.every_s:
            return
        self.last = now
        info = sim.last_info
        t = sim.solver.t
        frac = min(1.0, t / self.t_end) if self.t_end > 0 else 1.0
        eta = sim.wall_time * (1 - frac) / frac if frac > 0 else float("nan")
        msg = (f"t = {t:8.4f} / {self.t_end:g} s  wall {sim.wall_time:7.1f} s  ETA {eta:7.1f} s"
               f"  step {sim.solver.step_count}")
        if info is not None:
            msg += f"  dt {info.dt:.2e}  CG {info.cg_iterations:4d}  vmax {info.max_speed:.3f}"
        if self.tty:
            self.stream.write("\r" + msg + "   ")
            if force:
                self.stream.write("\n")
        else:
            self.stream.write(msg + "\n")
        self.stream.flush()


def prepare_out_dir(out_dir: str, force: bool):
    if os.path.exists(out_dir) and os.listdir(out_dir):
        if not force:
            raise FileExistsError(f"output folder {out_dir} already holds a run; "
                                  f"use --force to overwrite it")
        shutil.rmtree(out_dir)
    os.makedirs(os.path.join(out_dir, "snapshots"), exist_ok=True)


def run_scene(scene, s: dict, out_dir: str, force: bool = False, arch: str = "cpu",
              threads: int | None = None, quiet: bool = False, make_report: bool = True,
              extra_callbacks=None, attach=()) -> dict:
    """Run `scene` with resolved settings `s` into out_dir; returns the summary dict.
    Raises BlowUp (after writing what the run had) if the run blew up.

    extra_callbacks: {name: (fn(sim), schedule)} added to the Simulation.
    attach: callables attach(sim, scene, s, ps, out_dir), called once the standard writers
    are in place; each may add callbacks and finalizers (the recorder does)."""
    import taichi as ti
    prepare_out_dir(out_dir, force)
    marker = os.path.join(out_dir, INCOMPLETE)
    with open(marker, "w") as f:
        f.write("this run has not finished; its files are not a result\n")

    t_setup = time.perf_counter()
    solver, ps, used_arch = make_solver(scene, s, arch=arch, threads=threads)
    config = {"scene": scene.name, "settings": s, "taichi_version": ".".join(map(str, ti.__version__)),
              "arch": used_arch, "git_revision": git_revision(),
              "particles": ps.counts(), "command": " ".join(sys.argv)}
    write_yaml(os.path.join(out_dir, "config.yaml"), config)

    sim = Simulation(solver, s["t_end"])
    log = CsvStream(os.path.join(out_dir, "log.csv"), LOG_COLUMNS)

    def write_log(sim):
        i = sim.last_info
        if i is None:
            return
        log.write(dict(step=i.step, t=i.t, dt=i.dt, cg_iterations=i.cg_iterations,
                       cg_residual=i.cg_residual, cg_converged=int(i.cg_converged),
                       n_fluid=i.n_fluid, n_free_surface=i.n_free_surface,
                       max_speed=i.max_speed, kinetic_energy=i.kinetic_energy,
                       wall_s=sim.wall_time, removed=solver.removed_total,
                       removed_mass=solver.removed_total * solver.mass_val))
    sim.add_callback("log", write_log, IterationInterval(s["log_every"]))

    # per-phase timings, summed
    phase_totals = {}

    def add_timings(sim):
        if sim.last_info:
            for k, v in sim.last_info.timings.items():
                phase_totals[k] = phase_totals.get(k, 0.0) + v
    sim.add_callback("timings", add_timings, IterationInterval(1))

    cache = {"step": -1, "state": None}

    def current_state():
        """solver.state() once per step, shared by every callback that fires on it."""
        if cache["step"] != solver.step_count:
            cache["step"], cache["state"] = solver.step_count, solver.state()
        return cache["state"]

    snap_count = [0]
    last_state = {"state": None, "t": 0.0}

    def write_snapshot(sim):
        st = current_state()
        write_npz(os.path.join(out_dir, "snapshots", f"{snap_count[0]:06d}.npz"),
                  **snapshot_arrays(st, solver.t))
        snap_count[0] += 1
        last_state["state"], last_state["t"] = st, solver.t
    sim.add_callback("snapshots", write_snapshot, TimeInterval(s["output_interval"]))

    def keep_good(sim):       # the last good state, kept for a blow-up diagnostic
        last_state["state"], last_state["t"] = current_state(), solver.t
    sim.add_callback("keep_good", keep_good, IterationInterval(50))

    gauges = scene.gauges(s)
    h = s["h_over_dx"] * s["dx"]
    gstream = None
    if gauges:
        cols = ["t"] + list(gauges)
        gstream = CsvStream(os.path.join(out_dir, "gauges.csv"), cols)

        def write_gauges(sim):
            st = current_state()
            row = {"t": solver.t}
            for name, xg in gauges.items():
                row[name] = surface_elevation(xg, st, s["dx"], h, bed=float(scene.bed_elevation(s, xg)))
            gstream.write(row)
        sim.add_callback("gauges", write_gauges, TimeInterval(s["gauge_interval"]))

    pstream = {"s": None}

    def write_probes(sim):
        vals = scene.probes(s, current_state())
        if not vals:
            return
        if pstream["s"] is None:
            pstream["s"] = CsvStream(os.path.join(out_dir, "probes.csv"), ["t"] + list(vals))
        pstream["s"].write({"t": solver.t, **vals})
    sim.add_callback("probes", write_probes, TimeInterval(s["gauge_interval"]))

    ptimes = sorted(scene.profile_times(s))
    pxs = np.asarray(scene.profile_x(s), dtype=float)
    prof = {"stream": None, "k": 0}
    if ptimes and len(pxs):
        def write_profiles(sim):
            while prof["k"] < len(ptimes) and solver.t + 1e-12 >= ptimes[prof["k"]]:
                prof["k"] += 1
                st = current_state()
                for xp in pxs:
                    hh = surface_elevation(xp, st, s["dx"], h, bed=float(scene.bed_elevation(s, xp)))
                    row = scene.profile_row(s, solver.t, float(xp), hh)
                    if prof["stream"] is None:
                        prof["stream"] = CsvStream(os.path.join(out_dir, "profiles.csv"), list(row))
                    prof["stream"].write(row)
                prof["stream"].flush()
        sim.add_callback("profiles", write_profiles, IterationInterval(1))

    progress = Progress(s["t_end"], quiet=quiet)
    sim.add_callback("progress", progress, IterationInterval(1))
    for name, (fn, sched) in (extra_callbacks or {}).items():
        sim.add_callback(name, fn, sched)
    for fn in attach or ():
        fn(sim, scene, s, ps, out_dir)

    setup_s = time.perf_counter() - t_setup
    error = None
    try:
        sim.run()
    except BlowUp as e:
        error = str(e)
    finally:
        log.close()
        if gstream:
            gstream.close()
        if pstream["s"]:
            pstream["s"].close()
        if prof["stream"]:
            prof["stream"].close()
    progress(sim, force=True)

    final = last_state["state"] if error else solver.state()
    final_t = last_state["t"] if error else solver.t
    if final is not None:
        write_npz(os.path.join(out_dir, "last_good.npz" if error else "final.npz"),
                  **snapshot_arrays(final, final_t))

    steps = solver.step_count
    n_all = int(ps.n)
    n_fluid = ps.count(0)
    run = RunData(out_dir, final_state=final)
    cg = run.log.get("cg_iterations", np.array([]))
    summary = {
        "scene": scene.name, "status": "failed" if error else "finished", "error": error,
        "t_end_reached": final_t, "particles": ps.counts(), "steps": steps,
        "wall_time_s": sim.wall_time, "setup_time_s": setup_s,
        "particle_steps_per_s": n_fluid * steps / sim.wall_time if sim.wall_time > 0 else None,
        "all_particle_steps_per_s": n_all * steps / sim.wall_time if sim.wall_time > 0 else None,
        "mean_cg_iterations": float(cg.mean()) if len(cg) else None,
        "max_cg_iterations": int(cg.max()) if len(cg) else None,
        "cg_non_converged_steps": sim.cg_failures_total,
        "removed_particles": int(solver.removed_total),
        "phase_time_per_step_ms": {k: 1e3 * v / max(steps, 1) for k, v in phase_totals.items()},
    }
    if not error:
        try:
            summary["metrics"] = scene.metrics(s, run)
        except Exception as e:      # a metric that cannot be computed is reported, not hidden
            summary["metrics_error"] = f"{type(e).__name__}: {e}"
    write_json(os.path.join(out_dir, "summary.json"), summary)
    if final is not None:
        try:
            from app.plots import plot_pressure
            plot_pressure(final, os.path.join(out_dir, "final.png"),
                          title=f"{scene.name}: t = {final_t:.3f} s" + (" (last good state)" if error else ""),
                          outlines=ps.outlines)
        except Exception as e:
            summary["plot_error"] = str(e)
    if make_report and not error:
        scene.report(s, run, out_dir)
    if not error:
        os.remove(marker)
    else:
        with open(marker, "w") as f:
            f.write(f"this run failed: {error}\n")
        raise BlowUp(error)
    return summary
