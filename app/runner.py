"""Run a scene headless into an output folder (the contract of the engine issue)."""
from __future__ import annotations

import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time

import numpy as np

from app.gauges import surface_elevations
from app.pressure_field import probe_pressures, run_quality
from app.wall_loads import load_summary, plot_wall_loads, wall_loads
from app.report_context import ReportContext
from app.output import CsvStream, read_csv, snapshot_arrays, write_json, write_npz, write_yaml
from app.simulation import BlowUp, IterationInterval, Simulation, TimeInterval, WallInterval
from kernels.particles import FLUID

LOG_COLUMNS = ["step", "t", "dt", "cg_iterations", "cg_residual", "cg_converged", "n_fluid",
               "n_free_surface", "max_speed", "kinetic_energy", "wall_s", "removed", "removed_mass", "n_parted"]
INCOMPLETE = "INCOMPLETE"
CHECKPOINT = "checkpoint.npz"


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

    @staticmethod
    def load_snapshot(path: str) -> dict:
        """A snapshot file as arrays (see load_snapshot)."""
        return load_snapshot(path)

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


def perturb_fluid(ps, perturbation: float, seed: int):
    """Displace the fluid particles by normal random offsets of sd perturbation * dx (a
    round-off-sized change that makes repeated runs differ as round-off does)."""
    if not perturbation:
        return
    f = ps.kind == FLUID
    rng = np.random.default_rng(seed)
    ps.x[f] += rng.normal(0.0, perturbation * ps.dx, size=(int(f.sum()), 2))


def make_solver(scene, s: dict, arch: str = "cpu", threads: int | None = None, debug=False):
    """Build the particle set, start Taichi and create the solver."""
    from kernels.runtime import init_taichi
    ps = scene.particles(s)
    perturb_fluid(ps, s.get("perturbation", 0.0), s.get("seed", 0))
    used = init_taichi(arch=arch, precision=s["precision"], debug=debug, threads=threads)
    from kernels.settings import solver_arguments
    from kernels.solver import ISPHSolver, SolverParams
    prm = SolverParams(**solver_arguments(s))
    return ISPHSolver(ps, prm), ps, used


class Progress:
    """A progress bar and line: simulated time, wall time, ETA, dt, CG iterations.
    On a terminal it redraws one line, bar first; otherwise (a CI log) it prints a plain line
    every `every_s` seconds."""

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
            from app.render import text_bar
            self.stream.write("\r" + text_bar(frac, 20) + "  " + msg + "   ")
            if force:
                self.stream.write("\n")
        else:
            self.stream.write(msg + "\n")
        self.stream.flush()


def prepare_out_dir(out_dir: str, force: bool, estimate: dict | None = None, s: dict | None = None):
    """Create (or, with force, empty) the output folder and lock it for this run; refused
    with a message naming the path where it cannot be created or written, where it already
    holds a run (without force), or where another run holds its lock.  Returns the RunLock,
    which the caller releases when the run ends."""
    from app.preflight import LOCK_FILE, RunLock, check_writable, make_out_dir, output_bytes
    make_out_dir(out_dir)
    lock = RunLock(out_dir)
    try:
        held = [f for f in os.listdir(out_dir) if f != LOCK_FILE]
        if held:
            if not force:
                raise FileExistsError(f"output folder {out_dir} already holds a run; "
                                      f"use --force to overwrite it")
            for f in held:
                p = os.path.join(out_dir, f)
                shutil.rmtree(p) if os.path.isdir(p) and not os.path.islink(p) else os.remove(p)
        need = total = None
        if estimate is not None and s is not None:
            need, total = output_bytes(estimate["n"], s)
        warning = check_writable(out_dir, need, total)
        if warning:
            print(warning, file=sys.stderr)
        os.makedirs(os.path.join(out_dir, "snapshots"), exist_ok=True)
    except BaseException:
        lock.release()
        raise
    return lock


class OutputError(RuntimeError):
    """Writing the run's output failed (a full disk, an I/O error): the run stopped, its last
    checkpoint intact."""


class Interrupted(RuntimeError):
    """The run stopped on SIGINT/SIGTERM after writing a checkpoint; `isph resume` continues it."""

    def __init__(self, signum: int, t: float, out_dir: str):
        self.signum, self.t, self.out_dir = signum, t, out_dir
        name = signal.Signals(signum).name if signum else "a stop request"
        super().__init__(f"{name} at t = {t:.6g} s; checkpoint written to "
                         f"{os.path.join(out_dir, CHECKPOINT)}")


def run_scene(scene, s: dict, out_dir: str, force: bool = False, arch: str = "cpu",
              threads: int | None = None, quiet: bool = False, make_report: bool = True,
              extra_callbacks=None, attach=(), scene_source: str | None = None,
              allow_large: bool = False) -> dict:
    """Run `scene` with resolved settings `s` into out_dir; returns the summary dict.
    Refused (SettingError) before anything is allocated where the settings would not fit in
    this machine's memory (allow_large: try anyway), and before anything is written where
    out_dir cannot be created or written or another run holds it.
    Raises BlowUp (after writing what the run had) if the run blew up, Interrupted (after
    writing a checkpoint) on SIGINT/SIGTERM, OutputError (the last checkpoint intact) if
    writing the output failed.

    extra_callbacks: {name: (fn(sim), schedule)} added to the Simulation.
    attach: callables attach(sim, scene, s, ps, out_dir), called once the standard writers
    are in place; each may add callbacks and finalizers (the recorder does).
    scene_source: what `isph resume` passes to get_scene (default the scene's name)."""
    from app.preflight import check_size
    estimate = check_size(scene, s, allow_large=allow_large)
    lock = prepare_out_dir(out_dir, force, estimate, s)
    try:
        return SceneRun(scene, s, out_dir, arch=arch, threads=threads, quiet=quiet,
                        make_report=make_report, extra_callbacks=extra_callbacks, attach=attach,
                        scene_source=scene_source).execute()
    finally:
        lock.release()


def resume_run(run_dir: str, t_end: float | None = None, arch: str = "cpu",
               threads: int | None = None, quiet: bool = False, attach=()) -> dict:
    """Continue a run from its checkpoint (after an interruption, or past its t_end)."""
    import yaml

    from scenes import get_scene
    from scenes.base import SettingError
    from app.preflight import RunLock
    cfg_path = os.path.join(run_dir, "config.yaml")
    if not os.path.exists(cfg_path):
        raise SettingError(f"{run_dir} holds no run (no config.yaml)")
    lock = RunLock(run_dir)
    try:
        with open(cfg_path) as f:
            config = yaml.safe_load(f)
        ck = load_newest_checkpoint(run_dir)
        scene = get_scene(config.get("scene_source") or config["scene"])
        s = scene.resolve(config["settings"], {} if t_end is None else {"t_end": t_end})
        if ck["solver"]["t"] >= s["t_end"] - 1e-12:
            raise SettingError(f"the run in {run_dir} already reached t = "
                               f"{float(ck['solver']['t']):.6g} s (t_end {s['t_end']:g} s); "
                               f"give a later --t-end to continue it")
        return SceneRun(scene, s, run_dir, arch=arch, threads=threads, quiet=quiet,
                        attach=attach, scene_source=config.get("scene_source"), checkpoint=ck,
                        config=config).execute()
    finally:
        lock.release()


CHECKPOINT_NEXT = "checkpoint.next.npz"    # the new one, complete, before the renames
CHECKPOINT_PREV = "checkpoint.prev.npz"    # the one before the newest
CHECKPOINT_KEYS = ("x", "v", "p", "alive", "t", "step_count", "last_accel", "last_vmax",
                   "removed_total", "n")


class CheckpointDamaged(ValueError):
    """A checkpoint file that cannot be read back whole."""


def load_checkpoint(path: str) -> dict:
    """A checkpoint file read whole (every array decompressed and its CRC checked);
    CheckpointDamaged if it is truncated, corrupt or incomplete."""
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            solver = {k: z[k] for k in z.files if k != "meta"}
    except Exception as e:       # BadZipFile, zlib.error, EOFError, KeyError, ValueError
        raise CheckpointDamaged(f"{type(e).__name__}: {e}") from e
    missing = [k for k in CHECKPOINT_KEYS if k not in solver]
    if missing or not isinstance(meta, dict) or "offsets" not in meta:
        raise CheckpointDamaged(f"incomplete (missing {', '.join(missing) or 'its loop state'})")
    return {"meta": meta, "solver": solver}


def load_newest_checkpoint(run_dir: str) -> dict:
    """The newest checkpoint of a run that reads back whole: checkpoint.npz, else (a kill
    between the renames) checkpoint.next.npz, else the one before, checkpoint.prev.npz,
    with a warning that names the damaged file.  SettingError if none can be read."""
    from scenes.base import SettingError
    damaged = []
    for name in (CHECKPOINT, CHECKPOINT_NEXT, CHECKPOINT_PREV):
        path = os.path.join(run_dir, name)
        if not os.path.exists(path):
            continue
        try:
            ck = load_checkpoint(path)
        except CheckpointDamaged as e:
            damaged.append(f"{path} is damaged ({e})")
            continue
        for d in damaged:
            print(f"isph: warning: {d}; resuming from {path} "
                  f"(t = {float(ck['solver']['t']):.6g} s)", file=sys.stderr)
        return ck
    if not damaged:
        raise SettingError(f"{run_dir} holds no checkpoint ({CHECKPOINT}); it cannot be resumed")
    raise SettingError("; ".join(damaged) + ", and no earlier checkpoint reads back: the run "
                       f"cannot be resumed. Its log, gauges and snapshots up to then are still "
                       f"in {run_dir}; run the scene again with --force to start it afresh")


class SceneRun:
    """One run of a scene into its folder: the writers (log, snapshots, gauges, probes,
    profiles), checkpoints, signal handling, the summary and the report.  With `checkpoint`
    it continues a run: the solver and loop state are restored, the CSV streams are cut back
    to what they held at the checkpoint and appended to, later snapshots are dropped."""

    def __init__(self, scene, s, out_dir, arch="cpu", threads=None, quiet=False,
                 make_report=True, extra_callbacks=None, attach=(), scene_source=None,
                 checkpoint=None, config=None):
        self.scene, self.s, self.out_dir = scene, s, out_dir
        self.arch, self.threads, self.quiet = arch, threads, quiet
        self.make_report = make_report
        self.extra_callbacks, self.attach = extra_callbacks or {}, attach or ()
        self.scene_source = scene_source or scene.name
        self.ck = checkpoint
        self.config = config
        self.streams = {}
        self.offsets = checkpoint["meta"]["offsets"] if checkpoint else {}
        self.snap_count = checkpoint["meta"]["snap_count"] if checkpoint else 0
        self.profile_k = checkpoint["meta"]["profile_k"] if checkpoint else 0
        self.phase_totals = dict(checkpoint["meta"]["phase_totals"]) if checkpoint else {}
        self.cache = {"step": -1, "state": None}
        self.last_good = {"state": None, "t": 0.0}
        self.checkpoint_t = float(checkpoint["solver"]["t"]) if checkpoint else None
        self.checkpoint_step = None
        self.loop_started = False

    # ------------------------------------------------------------ helpers
    def path(self, *p):
        return os.path.join(self.out_dir, *p)

    def stream(self, key, filename, columns):
        """A CSV stream, opened at its first use. Resuming, a stream the checkpoint knew is
        cut back to its size then and appended to; one it did not know starts afresh."""
        st = self.streams.get(key)
        if st is None:
            path = self.path(filename)
            off = self.offsets.get(key)
            if off is not None and os.path.exists(path):
                with open(path, "r+b") as f:
                    f.truncate(off)
                st = CsvStream(path, columns, append=True)
            else:
                st = CsvStream(path, columns)
            self.streams[key] = st
        return st

    def current_state(self):
        """solver.state() once per step, shared by every callback that fires on it."""
        if self.cache["step"] != self.solver.step_count:
            self.cache["step"], self.cache["state"] = self.solver.step_count, self.solver.state()
        return self.cache["state"]

    # ------------------------------------------------------------ writers (callbacks)
    def write_log(self, sim):
        i = sim.last_info
        if i is None:
            return
        solver = self.solver
        self.stream("log", "log.csv", LOG_COLUMNS).write(dict(
            step=i.step, t=i.t, dt=i.dt, cg_iterations=i.cg_iterations,
            cg_residual=i.cg_residual, cg_converged=int(i.cg_converged), n_fluid=i.n_fluid,
            n_free_surface=i.n_free_surface, max_speed=i.max_speed,
            kinetic_energy=i.kinetic_energy, wall_s=sim.wall_time, removed=solver.removed_total,
            removed_mass=solver.removed_total * solver.mass_val, n_parted=i.n_parted))

    def add_timings(self, sim):
        if sim.last_info:
            for k, v in sim.last_info.timings.items():
                self.phase_totals[k] = self.phase_totals.get(k, 0.0) + v

    def write_snapshot(self, sim):
        st = self.current_state()
        write_npz(self.path("snapshots", f"{self.snap_count:06d}.npz"),
                  **snapshot_arrays(st, self.solver.t))
        self.snap_count += 1
        self.last_good["state"], self.last_good["t"] = st, self.solver.t

    def keep_good(self, sim):       # the last good state, kept for a blow-up diagnostic
        self.last_good["state"], self.last_good["t"] = self.current_state(), self.solver.t

    def write_gauges(self, sim):
        st, s = self.current_state(), self.s
        xs = list(self.gauges.values())
        levels = surface_elevations(xs, st, s["dx"], self.h,
                                    [float(self.scene.bed_elevation(s, xg)) for xg in xs])
        row = {"t": self.solver.t, **dict(zip(self.gauges, levels))}
        self.stream("gauges", "gauges.csv", ["t"] + list(self.gauges)).write(row)

    def write_probes(self, sim):
        vals = self.scene.probes(self.s, self.current_state())
        if vals:
            self.stream("probes", "probes.csv", ["t"] + list(vals)).write(
                {"t": self.solver.t, **vals})

    def write_pressures(self, sim):
        vals = probe_pressures(self.pressure_points, self.current_state(), self.h)
        self.stream("pressures", "pressures.csv", ["t"] + list(self.pressure_points)).write(
            {"t": self.solver.t, **vals})

    def write_wall_loads(self, sim):
        vals = wall_loads(self.segments, self.current_state(), self.s["dx"])
        self.stream("wall_loads", "wall_loads.csv", ["t"] + list(vals)).write(
            {"t": self.solver.t, **vals})

    def write_profiles(self, sim):
        s, solver = self.s, self.solver
        while self.profile_k < len(self.ptimes) and solver.t + 1e-12 >= self.ptimes[self.profile_k]:
            self.profile_k += 1
            st = self.current_state()
            levels = surface_elevations(self.pxs, st, s["dx"], self.h,
                                        [float(self.scene.bed_elevation(s, xp)) for xp in self.pxs])
            for xp, hh in zip(self.pxs, levels):
                row = self.scene.profile_row(s, solver.t, float(xp), hh)
                self.stream("profiles", "profiles.csv", list(row)).write(row)
            self.streams["profiles"].flush()

    def write_checkpoint(self, sim):
        """solver state + loop state + the size of every stream, written atomically."""
        for st in self.streams.values():
            st.flush()
        if self.checkpoint_step == self.solver.step_count:
            return       # this step's checkpoint is written: keep the one before it as it is
        meta = {"t": self.solver.t, "step": self.solver.step_count, "sim": sim.checkpoint_state(),
                "offsets": {k: st.f.tell() for k, st in self.streams.items()},
                "snap_count": self.snap_count, "profile_k": self.profile_k,
                "phase_totals": self.phase_totals}
        # the new checkpoint is written whole first (atomically); only then does the newest
        # become the previous one and the new one the newest: a failed write (a full disk)
        # leaves both as they were, a damaged newest falls back to the previous
        write_npz(self.path(CHECKPOINT_NEXT), meta=np.array(json.dumps(meta)),
                  **self.solver.checkpoint())
        if os.path.exists(self.path(CHECKPOINT)):
            os.replace(self.path(CHECKPOINT), self.path(CHECKPOINT_PREV))
        os.replace(self.path(CHECKPOINT_NEXT), self.path(CHECKPOINT))
        self.checkpoint_t, self.checkpoint_step = self.solver.t, self.solver.step_count

    # ------------------------------------------------------------ the run
    def _write_config(self, ps, used_arch):
        import taichi as ti
        run_info = {"taichi_version": ".".join(map(str, ti.__version__)), "arch": used_arch,
                    "git_revision": git_revision(), "command": " ".join(sys.argv)}
        if self.config is None:
            self.config = {"scene": self.scene.name, "scene_source": self.scene_source,
                           "settings": self.s, **run_info, "particles": ps.counts()}
            if self.settling:
                self.config["settling"] = self.settling
        else:       # a resumed run: the original settings stay, each resume is recorded
            self.config["settings"] = self.s
            self.config.setdefault("resumes", []).append(
                {"from_t": float(self.ck["solver"]["t"]), **run_info})
        write_yaml(self.path("config.yaml"), self.config)

    def _remove_later_snapshots(self):
        d = self.path("snapshots")
        os.makedirs(d, exist_ok=True)
        for f in os.listdir(d):
            if f.endswith(".npz") and f[:-4].isdigit() and int(f[:-4]) >= self.snap_count:
                os.remove(os.path.join(d, f))

    def execute(self) -> dict:
        """The run; OutputError (one message, the last checkpoint intact) where writing any
        of its files fails, before, during or after the time loop."""
        try:
            return self._execute()
        except OSError as e:
            self._stop_on_output_error(e, self.path(INCOMPLETE))

    def _execute(self) -> dict:
        s, scene = self.s, self.scene
        marker = self.path(INCOMPLETE)
        with open(marker, "w") as f:
            f.write("this run has not finished; its files are not a result\n")
        t_setup = time.perf_counter()
        self.solver, ps, used_arch = make_solver(scene, s, arch=self.arch, threads=self.threads)
        solver = self.solver
        self.settling = None
        if not self.ck and ps.settle is not None and s.get("settle_time", 0.0) > 0.0:
            # the scene asked for water at rest: relax it before t = 0 (ISPHSolver.settle)
            t0 = time.perf_counter()
            self.settling = solver.settle(s["settle_time"])
            self.settling["wall_s"] = time.perf_counter() - t0
            if not self.quiet:
                print(f"settled {int(ps.settle.sum())} particles for {s['settle_time']:g} s "
                      f"({self.settling['steps']} steps, {self.settling['wall_s']:.1f} s wall)",
                      file=sys.stderr)
        self._write_config(ps, used_arch)
        if self.ck:
            solver.restore(self.ck["solver"])
            self._remove_later_snapshots()
            self.last_good["state"], self.last_good["t"] = solver.state(), solver.t
            for stale in ("final.npz", "last_good.npz"):
                if os.path.exists(self.path(stale)):
                    os.remove(self.path(stale))

        sim = self.sim = Simulation(solver, s["t_end"])
        sim.add_callback("log", self.write_log, IterationInterval(s["log_every"]))
        sim.add_callback("timings", self.add_timings, IterationInterval(1))
        sim.add_callback("snapshots", self.write_snapshot, TimeInterval(s["output_interval"]))
        sim.add_callback("keep_good", self.keep_good, IterationInterval(50))
        self.gauges = scene.gauges(s)
        self.h = s["h_over_dx"] * s["dx"]
        if self.gauges:
            sim.add_callback("gauges", self.write_gauges, TimeInterval(s["gauge_interval"]))
        sim.add_callback("probes", self.write_probes, TimeInterval(s["gauge_interval"]))
        self.pressure_points = scene.pressure_probes(s)
        if self.pressure_points:
            sim.add_callback("pressures", self.write_pressures, TimeInterval(s["gauge_interval"]))
        self.segments = scene.wall_segments(s)
        if self.segments:
            sim.add_callback("wall_loads", self.write_wall_loads, TimeInterval(s["gauge_interval"]))
        self.ptimes = sorted(scene.profile_times(s))
        self.pxs = np.asarray(scene.profile_x(s), dtype=float)
        if self.ptimes and len(self.pxs):
            sim.add_callback("profiles", self.write_profiles, IterationInterval(1))
        progress = Progress(s["t_end"], quiet=self.quiet)
        sim.add_callback("progress", progress, IterationInterval(1))
        for name, (fn, sched) in self.extra_callbacks.items():
            sim.add_callback(name, fn, sched)
        for fn in self.attach:
            fn(sim, scene, s, ps, self.out_dir)
        # checkpoints last, so that every writer of a step has written before it
        sim.add_callback("checkpoint_wall", self.write_checkpoint, WallInterval(s["checkpoint_wall_s"]))
        if s["checkpoint_interval"]:
            sim.add_callback("checkpoint", self.write_checkpoint,
                             TimeInterval(s["checkpoint_interval"], start=s["checkpoint_interval"]))
        if self.ck:
            sim.restore_state(self.ck["meta"]["sim"])
            # the streams the checkpoint knew are cut back now, before anything is appended
            for key, fname in (("log", "log.csv"), ("gauges", "gauges.csv"),
                               ("probes", "probes.csv"), ("profiles", "profiles.csv"),
                               ("pressures", "pressures.csv"), ("wall_loads", "wall_loads.csv")):
                if key in self.offsets and os.path.exists(self.path(fname)):
                    with open(self.path(fname)) as f:
                        cols = f.readline().strip().split(",")
                    self.stream(key, fname, cols)
                elif key not in self.offsets and os.path.exists(self.path(fname)):
                    os.remove(self.path(fname))   # written after the checkpoint

        self.stream("log", "log.csv", LOG_COLUMNS)     # there from the start, even if step 1 fails
        setup_s = time.perf_counter() - t_setup
        error, interrupted, output_error = None, None, None
        old_handlers = self._install_signal_handlers(sim)
        self.loop_started = True
        try:
            sim.run()
            if sim.stop_requested:
                interrupted = sim.stop_signal
        except BlowUp as e:
            error = str(e)
        except OSError as e:       # a writer failed: a full disk, an I/O error
            output_error = e
        finally:
            self._restore_signal_handlers(old_handlers)
            if error is None and output_error is None:
                try:
                    self.write_checkpoint(sim)   # interrupted or finished: a run can go on
                except OSError as e:
                    output_error = e
            for st in self.streams.values():
                try:
                    st.close()
                except OSError:
                    pass
        progress(sim, force=True)
        if output_error is not None:
            self._stop_on_output_error(output_error, marker)
        if interrupted is not None:
            with open(marker, "w") as f:
                f.write(f"this run was interrupted at t = {solver.t:.6g} s; continue it with "
                        f"`isph resume {self.out_dir}`\n")
            raise Interrupted(interrupted, solver.t, self.out_dir)
        return self._finish(sim, ps, error, setup_s, marker)

    def _stop_on_output_error(self, e: OSError, marker: str):
        """Writing failed: say what and where, and which checkpoint is intact."""
        why = "the disk is full" if e.errno in (errno.ENOSPC, errno.EDQUOT) else \
            (e.strerror or str(e))
        what = getattr(e, "filename", None) or self.out_dir
        if self.checkpoint_t is not None:
            kept = (f"the last checkpoint ({os.path.join(self.out_dir, CHECKPOINT)}, "
                    f"t = {self.checkpoint_t:.6g} s) is intact: free space and continue "
                    f"with `isph resume {self.out_dir}`")
        else:
            kept = "no checkpoint had been written yet: free space and run it again with --force"
        solver = getattr(self, "solver", None)
        when = f" at t = {solver.t:.6g} s" if self.loop_started else " before the time loop"
        try:
            with open(marker, "w") as f:
                f.write(f"this run stopped{when}: writing failed ({why})\n")
        except OSError:
            pass
        raise OutputError(f"writing {what} failed{when} ({why}); {kept}")

    def _install_signal_handlers(self, sim):
        """SIGINT/SIGTERM: finish the current step, write a checkpoint, stop. A second
        signal stops at once (KeyboardInterrupt)."""
        if threading.current_thread() is not threading.main_thread():
            return None
        sim.stop_signal = 0

        def handler(signum, frame):
            if sim.stop_requested:
                raise KeyboardInterrupt
            sim.stop_requested, sim.stop_signal = True, signum
        old = {}
        for sig in (signal.SIGINT, signal.SIGTERM):
            old[sig] = signal.signal(sig, handler)
        return old

    @staticmethod
    def _restore_signal_handlers(old):
        for sig, h in (old or {}).items():
            signal.signal(sig, h)

    def _finish(self, sim, ps, error, setup_s, marker) -> dict:
        scene, s, solver, out_dir = self.scene, self.s, self.solver, self.out_dir
        final = self.last_good["state"] if error else solver.state()
        final_t = self.last_good["t"] if error else solver.t
        if final is not None:
            write_npz(self.path("last_good.npz" if error else "final.npz"),
                      **snapshot_arrays(final, final_t))
        steps = solver.step_count
        n_all, n_fluid = int(ps.n), ps.count(0)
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
            "dt_cut_steps": sim.dt_cut_steps,
            "removed_particles": int(solver.removed_total),
            # the position correction's displacement held by the wall guard / cut to
            # position_correction_limit, in particle-steps (this process's steps)
            "position_correction_held": int(solver.corrector.shift_held[None]),
            "position_correction_limited": int(solver.corrector.shift_limited[None]),
            # fluid_contact: particle-steps whose closing velocity was removed (this process)
            "fluid_contacts": int(solver.fluid_contact.hits[None]) if solver.fluid_contact else 0,
            "resumed": len(self.config.get("resumes", [])),
            "phase_time_per_step_ms": {k: 1e3 * v / max(steps, 1)
                                       for k, v in self.phase_totals.items()},
        }
        H = scene.pressure_depth(s)
        snaps = run.snapshot_files()
        if H and snaps:
            # the pressure field's quality over the snapshots (app/pressure_field.py), in
            # units of rho0 g H
            summary["pressure_field"] = run_quality([load_snapshot(f) for f in snaps],
                                                    s["dx"], 1000.0 * 9.81 * H)
        if self.segments and os.path.exists(self.path("wall_loads.csv")):
            summary["wall_loads"] = load_summary(read_csv(self.path("wall_loads.csv")),
                                                 self.segments)
        if not error:
            try:
                summary["metrics"] = scene.metrics(s, run)
            except Exception as e:      # a metric that cannot be computed is reported, not hidden
                summary["metrics_error"] = f"{type(e).__name__}: {e}"
        write_json(self.path("summary.json"), summary)
        if final is not None:
            try:
                from app.plots import plot_pressure, plot_pressure_probes
                plot_pressure(final, self.path("final.png"),
                              title=f"{scene.name}: t = {final_t:.3f} s"
                              + (" (last good state)" if error else ""), outlines=ps.outlines,
                              vrange=scene.pressure_colour_range(s))
                if os.path.exists(self.path("wall_loads.csv")) and self.segments:
                    plot_wall_loads(read_csv(self.path("wall_loads.csv")), self.segments,
                                    self.path("wall_loads.png"),
                                    title=f"{scene.name}: wall loads (dx = {s['dx']:g} m)")
                if os.path.exists(self.path("pressures.csv")):
                    plot_pressure_probes(read_csv(self.path("pressures.csv")),
                                         self.path("pressures.png"), title=f"{scene.name}: "
                                         f"pressure probes (dx = {s['dx']:g} m)",
                                         points=self.pressure_points)
            except Exception as e:
                summary["plot_error"] = str(e)
        if self.make_report and not error:
            scene.report(s, run, ReportContext(out_dir))
        if not error:
            os.remove(marker)
        else:
            with open(marker, "w") as f:
                f.write(f"this run failed: {error}\n")
            raise BlowUp(error)
        return summary
