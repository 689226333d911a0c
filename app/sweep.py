"""`isph sweep`: run a grid of settings, tabulate cost against accuracy, plot the trade-off.

    isph sweep SCENE --vary dx=0.02,0.014 --vary cg_tol=1e-3,1e-6 [--set k=v ...]
                     [--repeat N] [--jobs N] [--out DIR] [--scheduler ADDRESS]

The grid is the cartesian product of the --vary lists (values read as YAML, so `dt=null`
is the adaptive step).  Every grid point is resolved by the scene first: a bad value stops
the sweep, exit 2, before any run starts.  Each run is one task, `python -m app.cli run
SCENE --set ... --out DIR/runs/NAME --threads 1 --quiet --force` in a subprocess, handed to
an executor: a local pool of --jobs concurrent processes (concurrent.futures), or, with
--scheduler, a Dask distributed cluster (`distributed.Client(address).submit`).

The sweep folder holds runs/NAME/ (one ordinary run folder per grid point, NAME made from
its varied settings, e.g. `dx=0.02,cg_tol=0.001`), sweep.csv (one row per run), pareto.png
(headline error against wall time, the non-dominated runs joined) and convergence.png
(error against dx, one line per combination of the other varied settings).  A run folder
that holds a finished run of the same settings (summary.json status finished, no INCOMPLETE
file, config.yaml settings equal) is reused, so running the same command again only
rebuilds the table and the plots, and an interrupted sweep resumes where it stopped.

--repeat N runs every grid point N times, differing only at round-off: the fluid particles
displaced at the start by a random offset of sd `perturbation` dx (1e-6 unless --set) with
seed k for run k (the run named NAME,seed=k).  Where a point has more than one run,
sweep_points.csv gives each point's mean, standard deviation, least and largest value of the
cost and of the errors, and the plots draw the means with +- one standard deviation as
error bars (the Pareto front joins the means).  Tables merged with --merge are grouped the
same way.
"""
from __future__ import annotations

import argparse
import concurrent.futures
import csv
import itertools
import json
import math
import os
import subprocess
import sys
import time

import yaml

from kernels.settings import _yaml_float
from scenes.base import SettingError

# ------------------------------------------------------------------ what to tabulate
# Per scene: the metric keys (summary.json "metrics") that become columns of sweep.csv, and
# the error axes of the plots (the first is the headline error; pareto.png and
# convergence.png get one panel per entry).  `scale` turns the stored value into the plotted
# one (a fraction into %).
HEADLINE = {
    "ozmen2014": {
        "columns": ["table1_mean_err_run", "table1_max_err_run", "table1_n_reached",
                    "table2_mean_err_run", "table2_max_err_run", "table2_n_reached",
                    "front_final"],
        "plot": [
            {"key": "table1_mean_err_run", "label": "Table 1 (profiles) mean error [%]",
             "scale": 1.0, "reference": ("paper 9.24 %", 9.24)},
            {"key": "table2_mean_err_run", "label": "Table 2 (gauges) mean error [%]",
             "scale": 1.0, "reference": ("paper 12.42 %", 12.42)},
        ],
    },
    "sill": {
        "columns": ["G4_rms_depth_error_m", "G20_rms_depth_error_m", "G4_arrival_sim_s",
                    "G20_arrival_sim_s", "G4_peak_max_rel_error_pct",
                    "G20_peak_max_rel_error_pct"],
        "plot": [
            {"key": "G4_rms_depth_error_m", "label": "G4 depth RMS error [m]", "scale": 1.0},
            {"key": "G20_rms_depth_error_m", "label": "G20 depth RMS error [m]", "scale": 1.0},
        ],
    },
    "dambreak": {
        "columns": ["front_mean_rel_error", "front_mean_signed_error"],
        "plot": [
            {"key": "front_mean_rel_error",
             "label": "surge front vs Martin & Moyce, mean |rel. error| [%]", "scale": 100.0},
        ],
    },
    "hydrostatic": {
        "columns": ["pressure_rms_error", "max_speed_run", "fluid_outside_walls"],
        "plot": [
            {"key": "pressure_rms_error", "label": "interior pressure RMS error [% of rho0 g H]",
             "scale": 100.0},
        ],
    },
}

# settings always written to sweep.csv (resolved values), varied or not: the speed/accuracy
# knobs, so that the tables of several sweeps can be read side by side
KNOBS = ["dx", "dt", "courant", "cg_tol", "beta", "h_over_dx", "precision", "shifting",
         "perturbation", "seed"]

# --repeat: the runs of a point differ by this random displacement (in dx) of the fluid
# particles at the start, seed k for run k (the validation's value)
REPEAT_PERTURBATION = 1e-6
REPEAT_KEY = "seed"        # the setting that tells a point's repeated runs apart

RUN_COLUMNS = ["fluid_particles", "steps", "t_end_reached", "wall_time_s", "process_time_s",
               "mean_cg_iterations", "cg_non_converged_steps", "particle_steps_per_s"]

def _max_err(table):
    def f(m):
        errs = [r.get("err_run") for r in m.get(table) or [] if isinstance(r, dict)]
        errs = [e for e in errs if isinstance(e, (int, float))]
        return max(errs) if errs else None
    return f


# columns computed from a run's metrics (the paper's time-step sensitivity is stated as the
# largest error, so the largest of each table is kept beside the mean)
DERIVED = {"table1_max_err_run": _max_err("table1"), "table2_max_err_run": _max_err("table2")}

TASK_FILE = "sweep_task.json"     # what the task left in the run folder (rc, command, times)
INCOMPLETE = "INCOMPLETE"         # the runner's marker of a run that is not a result


def headline(scene_name: str, metrics_seen=()) -> dict:
    """The HEADLINE entry of a scene; for a scene without one, every numeric top-level
    metric is a column and there is no error axis (unless --error names one)."""
    if scene_name in HEADLINE:
        return HEADLINE[scene_name]
    return {"columns": sorted(metrics_seen), "plot": []}


# ------------------------------------------------------------------ the grid
def split_values(text: str) -> list:
    """'0.02,0.014,[1,2]' -> ['0.02', '0.014', '[1,2]']: commas inside brackets stay."""
    out, depth, cur = [], 0, ""
    for ch in text:
        if ch in "[{(":
            depth += 1
        elif ch in "]})":
            depth -= 1
        if ch == "," and depth == 0:
            out.append(cur)
            cur = ""
        else:
            cur += ch
    out.append(cur)
    return [v.strip() for v in out]


def parse_vary(items) -> dict:
    """--vary key=v1,v2,... (each value read as YAML) -> {key: [values]} in the given order."""
    out = {}
    for it in items or []:
        if "=" not in it:
            raise SettingError(f"--vary expects key=value1,value2,..., got {it!r}")
        k, v = it.split("=", 1)
        k = k.strip()
        if not k:
            raise SettingError(f"--vary expects key=value1,value2,..., got {it!r}")
        if k in out:
            raise SettingError(f"--vary {k}: given twice (list all its values in one --vary)")
        vals = []
        for s in split_values(v):
            if s == "":
                raise SettingError(f"--vary {k}: an empty value in {v!r}")
            try:
                vals.append(_yaml_float(yaml.safe_load(s)))
            except yaml.YAMLError as e:
                raise SettingError(f"--vary {k}: cannot read {s!r} as YAML ({e})")
        names = [format_value(x) for x in vals]
        if len(set(names)) != len(names):
            raise SettingError(f"--vary {k}: a value is listed twice ({v!r})")
        out[k] = vals
    return out


def expand_grid(vary: dict) -> list:
    """The cartesian product of the varied values: a list of {key: value} (the first key
    varies slowest).  No --vary at all is one run at the given settings."""
    keys = list(vary)
    return [dict(zip(keys, combo)) for combo in itertools.product(*(vary[k] for k in keys))]


def format_value(v) -> str:
    """A value as it appears in a run name and in sweep.csv (exact, short, YAML-readable)."""
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, (list, tuple)):
        return "[" + ",".join(format_value(x) for x in v) + "]"
    return str(v)


_UNSAFE = set('/\\:*?"<>| \t\n')


def run_name(point: dict) -> str:
    """The run's sub-folder name, from its varied settings: 'dx=0.02,cg_tol=0.001'."""
    if not point:
        return "base"
    name = ",".join(f"{k}={format_value(v)}" for k, v in point.items())
    return "".join("_" if c in _UNSAFE else c for c in name)


def yaml_value(v) -> str:
    """A value as a --set argument that reads back (as YAML) to the same value
    (1e-06 is written 1.0e-06, which YAML 1.1 reads as a float)."""
    return yaml.safe_dump(v, default_flow_style=True).strip().removesuffix("...").strip()


def _normal(settings: dict) -> dict:
    """Settings as they read back from config.yaml (to compare a stored run's settings)."""
    return yaml.safe_load(yaml.safe_dump(settings, sort_keys=True))


def repeat_grid(vary: dict, sets: dict, repeat: int) -> tuple[dict, dict]:
    """--repeat N: (vary, sets) with the seed varied over 0..N-1 (innermost) and the
    perturbation set (REPEAT_PERTURBATION unless given).  N = 1 changes nothing."""
    if not isinstance(repeat, int) or repeat < 1:
        raise SettingError(f"--repeat must be a whole number of at least 1, got {repeat!r}")
    if repeat == 1:
        return vary, sets
    if REPEAT_KEY in vary or REPEAT_KEY in sets:
        raise SettingError(f"--repeat varies '{REPEAT_KEY}' itself: do not --vary or --set it")
    sets = {**sets, "perturbation": sets.get("perturbation", REPEAT_PERTURBATION)}
    if not sets["perturbation"] or sets["perturbation"] <= 0:
        raise SettingError("--repeat needs a perturbation above 0 (the runs would be the same)")
    return {**vary, REPEAT_KEY: list(range(repeat))}, sets


def plan(scene, vary: dict, sets: dict, config: dict | None = None) -> list:
    """Resolve every grid point with the scene (a SettingError names the run and the
    setting); returns [{"name", "point", "overrides", "settings"}]."""
    both = sorted(set(vary) & set(sets))
    if both:
        raise SettingError(f"setting '{both[0]}' is given both by --set and by --vary")
    tasks, seen = [], {}
    for raw in expand_grid(vary):
        try:
            s = scene.resolve(config or {}, sets, raw)
        except SettingError as e:
            raise SettingError(f"run {run_name(raw)}: {e}") from None
        point = {k: s[k] for k in raw}            # the values as the scene reads them
        name = run_name(point)
        if name in seen:
            raise SettingError(f"--vary: {seen[name]} and {run_name(raw)} are the same run "
                               f"({name}); list each value once")
        seen[name] = run_name(raw)
        tasks.append({"name": name, "point": point, "overrides": {**sets, **point},
                      "settings": s})
    return tasks


# ------------------------------------------------------------------ one run (the task)
def run_task(task: dict) -> dict:
    """Run one grid point in a subprocess `python -m app.cli run ...` and return what it
    left: the task's rc, its summary.json (or why there is none), the process wall time.
    Runs wherever the executor puts it (a local thread, a Dask worker); writes TASK_FILE
    into the run folder."""
    out = task["out"]
    if task.get("resume"):       # an interrupted run of these settings: on from its checkpoint
        cmd = [sys.executable, "-m", "app.cli", "resume", out,
               "--threads", str(task.get("threads", 1)), "--quiet",
               "--arch", task.get("arch", "cpu")]
    else:
        cmd = [sys.executable, "-m", "app.cli", "run", task["scene"], "--out", out,
               "--threads", str(task.get("threads", 1)), "--quiet", "--force",
               "--arch", task.get("arch", "cpu")]
        for k, v in task["overrides"].items():
            cmd += ["--set", f"{k}={yaml_value(v)}"]
    env = dict(os.environ)
    src = task.get("source_root")
    if src and os.path.isdir(os.path.join(src, "app")):      # run the sweep's own code
        env["PYTHONPATH"] = src + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    t0 = time.time()
    timeout = task.get("timeout")
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, env=env,
                           timeout=timeout if timeout else None, cwd=src or None)
        rc, stdout, stderr = p.returncode, p.stdout, p.stderr
    except subprocess.TimeoutExpired as e:
        rc = None
        stdout = e.stdout.decode() if isinstance(e.stdout, bytes) else (e.stdout or "")
        stderr = (e.stderr.decode() if isinstance(e.stderr, bytes) else (e.stderr or "")) + \
            f"\nsweep: killed after the --timeout of {timeout} s\n"
    t1 = time.time()
    # exit 0: finished, 3: blew up (summary.json says so); anything else crashed, and a
    # summary.json in the folder, if any, is not this run's
    summary = read_summary(out) if rc in (0, 3) else None
    rec = {"name": task["name"], "rc": rc, "command": cmd, "started": t0, "ended": t1,
           "process_time_s": t1 - t0, "host": os.uname().nodename,
           "stderr_tail": stderr[-4000:], "stdout_tail": stdout[-2000:], "summary": summary}
    if os.path.isdir(out):
        from app.output import write_json
        write_json(os.path.join(out, TASK_FILE), rec)
    return rec


def read_summary(run_dir: str):
    path = os.path.join(run_dir, "summary.json")
    if not os.path.exists(path):
        return None
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


def same_settings(stored: dict, wanted: dict, defaults: dict | None = None) -> bool:
    """Whether a stored run's settings are `wanted`.  A setting the stored run lacks (one
    added to the code after it ran) matches when wanted at its default; one the code no
    longer has is ignored."""
    a, b = _normal(stored), _normal(wanted)
    d = _normal(defaults or {})
    for k, v in b.items():
        if k in a:
            if a[k] != v:
                return False
        elif k not in d or d[k] != v:
            return False
    return True


def reusable(run_dir: str, settings: dict, keep_failed: bool = False, defaults=None):
    """The stored record of a run folder that holds this run finished (or, with keep_failed,
    a recorded blow-up) with the same settings (same_settings); None if the run must be
    (re)done."""
    summary = read_summary(run_dir)
    if summary is None:
        return None
    done = summary.get("status") == "finished" and not os.path.exists(
        os.path.join(run_dir, INCOMPLETE))
    failed = keep_failed and summary.get("status") == "failed"
    if not (done or failed):
        return None
    if not stored_settings_match(run_dir, settings, defaults):
        return None
    rec = {"summary": summary, "reused": True}
    tf = os.path.join(run_dir, TASK_FILE)
    if os.path.exists(tf):
        try:
            with open(tf) as f:
                old = json.load(f)
            rec.update(rc=old.get("rc"), process_time_s=old.get("process_time_s"),
                       stderr_tail=old.get("stderr_tail", ""))
        except (OSError, ValueError):
            pass
    return rec


def resumable(run_dir: str, settings: dict, defaults=None) -> bool:
    """Whether run_dir holds an interrupted run of these settings (same_settings) that can
    go on from its checkpoint: marked INCOMPLETE, a checkpoint on disk, and no summary that
    says it finished or blew up.  A paper-quality case of hours is then not started again
    from t = 0 after a stop (SIGINT/SIGTERM write a checkpoint, a kill leaves the last
    periodic one)."""
    if not os.path.exists(os.path.join(run_dir, INCOMPLETE)):
        return False
    if not any(os.path.exists(os.path.join(run_dir, f))
               for f in ("checkpoint.npz", "checkpoint.prev.npz")):
        return False
    summary = read_summary(run_dir)
    if summary is not None and summary.get("status") in ("finished", "failed"):
        return False
    return stored_settings_match(run_dir, settings, defaults)


def stored_settings_match(run_dir: str, settings: dict, defaults=None) -> bool:
    """Whether the run folder's config.yaml holds `settings` (same_settings); False where it
    cannot be read."""
    try:
        with open(os.path.join(run_dir, "config.yaml")) as f:
            cfg = yaml.safe_load(f) or {}
    except (OSError, yaml.YAMLError):
        return False
    return same_settings(cfg.get("settings") or {}, settings, defaults)


# ------------------------------------------------------------------ executors
class LocalExecutor:
    """--jobs concurrent runs on this machine.  Each run is its own process (the task starts
    it), so a thread pool that waits on them is all concurrent.futures needs."""

    def __init__(self, jobs: int):
        self.pool = concurrent.futures.ThreadPoolExecutor(max_workers=max(1, jobs))

    def map_unordered(self, fn, tasks):
        futs = {self.pool.submit(fn, t): t for t in tasks}
        try:
            for f in concurrent.futures.as_completed(futs):
                yield futs[f], f.result()
        finally:
            for f in futs:
                f.cancel()

    def close(self):
        self.pool.shutdown(wait=True, cancel_futures=True)


class DaskExecutor:
    """The runs on a Dask distributed cluster: Client(address).submit(run_task, task).
    A worker runs the same subprocess; --out must be a folder the workers can write (a shared
    file system) for the run folders to be kept, the table is built from what the tasks
    return either way."""

    def __init__(self, address):
        try:
            from distributed import Client
        except ImportError:
            raise SettingError("--scheduler needs Dask: pip install 'isph-hump[dask]' "
                               "(dask[distributed])") from None
        self.client = Client(address)

    def map_unordered(self, fn, tasks):
        from distributed import as_completed
        futs = {}
        for t in tasks:
            futs[self.client.submit(fn, t, pure=False, key=f"isph-run-{t['name']}-{time.time_ns()}")] = t
        for f in as_completed(list(futs)):
            yield futs[f], f.result()

    def close(self):
        self.client.close()


# ------------------------------------------------------------------ the table
def _num(v):
    if isinstance(v, bool):
        return int(v)
    if isinstance(v, (int, float)):
        return v
    return None


def build_rows(scene_name: str, tasks: list, records: dict, vary_keys: list,
               extra_columns=()) -> tuple[list, list]:
    """(columns, rows) of sweep.csv: settings, run cost, status, the scene's errors."""
    metrics_seen = set()
    for r in records.values():
        for k, v in ((r.get("summary") or {}).get("metrics") or {}).items():
            if _num(v) is not None:
                metrics_seen.add(k)
    hl = headline(scene_name, metrics_seen)
    mcols = list(hl["columns"]) + [c for c in extra_columns if c not in hl["columns"]]
    set_cols = list(vary_keys) + [k for k in KNOBS if k not in vary_keys]
    columns = ["run", "status", "error"] + set_cols + RUN_COLUMNS + mcols + ["reused"]
    rows = []
    for t in tasks:
        r = records.get(t["name"]) or {}
        sm = r.get("summary") or {}
        row = {"run": t["name"]}
        for k in set_cols:
            row[k] = format_value(t["settings"].get(k))
        if not r:
            row["status"], row["error"] = "not run", ""
        elif sm.get("status") == "finished" and (r.get("reused") or r.get("rc") == 0):
            row["status"], row["error"] = "finished", ""
            if sm.get("metrics_error"):
                row["error"] = "metrics: " + sm["metrics_error"]
        else:
            row["status"] = "failed"
            row["error"] = sm.get("error") or _last_line(r.get("stderr_tail", "")) or \
                f"exit code {r.get('rc')}"
        parts = sm.get("particles") or {}
        row["fluid_particles"] = parts.get("fluid")
        row["steps"] = sm.get("steps")
        row["t_end_reached"] = sm.get("t_end_reached")
        row["wall_time_s"] = sm.get("wall_time_s")
        row["process_time_s"] = r.get("process_time_s")
        row["mean_cg_iterations"] = sm.get("mean_cg_iterations")
        row["cg_non_converged_steps"] = sm.get("cg_non_converged_steps")
        row["particle_steps_per_s"] = sm.get("particle_steps_per_s")
        m = sm.get("metrics") or {}
        for k in mcols:
            row[k] = _num(DERIVED[k](m) if k in DERIVED and k not in m else m.get(k))
        row["reused"] = int(bool(r.get("reused")))
        rows.append(row)
    return columns, rows


def _last_line(text: str) -> str:
    lines = [ln.strip() for ln in (text or "").splitlines() if ln.strip()]
    err = [ln for ln in lines if "error" in ln.lower() or "stopped" in ln.lower()]
    return (err or lines or [""])[-1][:300]


def _cell(v):
    if v is None:
        return ""
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.6g}"
    return str(v)


def write_csv(path: str, columns: list, rows: list):
    from app.output import atomic_write_text
    import io
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow([_cell(r.get(c)) for c in columns])
    atomic_write_text(path, buf.getvalue())


# ------------------------------------------------------------------ Pareto front and plots
def pareto_front(points) -> list:
    """Indices of the non-dominated points of [(cost, error), ...] (both minimised), sorted
    by cost.  A point is dominated when another is no worse in both and better in one; points
    with a missing or non-finite coordinate take no part."""
    ok = [i for i, (c, e) in enumerate(points)
          if c is not None and e is not None and math.isfinite(c) and math.isfinite(e)]
    front = []
    for i in ok:
        ci, ei = points[i]
        dominated = any((points[j][0] <= ci and points[j][1] <= ei)
                        and (points[j][0] < ci or points[j][1] < ei) for j in ok if j != i)
        if not dominated:
            front.append(i)
    return sorted(front, key=lambda i: (points[i][0], points[i][1]))


def _short_label(row, vary_keys, defaults=None):
    """The run's varied settings; with `defaults` (a merged table) only those that differ
    from the scene's defaults ('defaults' when none does)."""
    if defaults is None:
        return ",".join(f"{k}={row[k]}" for k in vary_keys) or row["run"]
    diff = [f"{k}={row[k]}" for k in vary_keys
            if k in defaults and row.get(k) != format_value(defaults[k])]
    return ",".join(diff) or "defaults"


def _error_value(row, axis):
    v = row.get(axis["key"])
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return None
    return float(v) * axis.get("scale", 1.0)


def _error_spread(row, axis):
    """A point's standard deviation of the error (0 for a single run)."""
    v = row.get(axis["key"] + "_sd")
    return 0.0 if v is None else float(v) * axis.get("scale", 1.0)


def _style(i):
    """Colour and marker of group i (20 colours, then the markers change)."""
    import matplotlib
    cmap = matplotlib.colormaps["tab20"]
    return cmap((2 * i) % 20 + (i // 10) % 2), "osD^v<>p"[(i // 20) % 8]


def _plain_log_axis(ax):
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter
    ax.set_xscale("log")
    ax.xaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.xaxis.set_minor_formatter(NullFormatter())


MAX_TEXT_LABELS = 8     # more runs than this: numbered points and a key beside the plots


def plot_pareto(path: str, scene_name: str, rows: list, axes_spec: list, vary_keys: list,
                defaults=None):
    """Error against wall time, one panel per error axis: every run a point with its label
    (or its row number in sweep.csv and a key, when there are many), the non-dominated runs
    joined, the failed runs marked x at the top edge."""
    from app.plots import plt, save_figure
    n = len(axes_spec)
    shown = [i for i, r in enumerate(rows) if r["status"] != "not run"]
    numbered = len(shown) > MAX_TEXT_LABELS
    fig, axs = plt.subplots(1, n, figsize=(6.5 * n + (3.2 if numbered else 0), 5),
                            squeeze=False)
    label = {i: _short_label(rows[i], vary_keys, defaults) for i in shown}
    for ax, spec in zip(axs[0], axes_spec):
        pts, idx, failed = [], [], []
        for i in shown:
            r = rows[i]
            t, e = r.get("wall_time_s"), _error_value(r, spec)
            if r["status"] == "finished" and t is not None and e is not None:
                pts.append((float(t), e))
                idx.append(i)
            elif r.get("wall_time_s") is not None:
                failed.append(i)
        tr = er = 1.0
        if pts:
            tr = math.log(max(p[0] for p in pts) / min(p[0] for p in pts)) or 1.0
            er = (max(p[1] for p in pts) - min(p[1] for p in pts)) or 1.0
        for k, ((t, e), i) in enumerate(zip(pts, idx)):
            ax.plot(t, e, "o", color="C0", ms=5)
            if rows[i].get("runs", 1) > 1:        # a point's mean and its runs' spread
                ax.errorbar(t, e, yerr=_error_spread(rows[i], spec),
                            xerr=rows[i].get("wall_time_s_sd") or 0.0, fmt="none",
                            ecolor="C0", elinewidth=0.8, capsize=2)
            near = sum(abs(math.log(t / pts[j][0])) < 0.04 * tr and
                       abs(e - pts[j][1]) < 0.04 * er for j in range(k))
            ax.annotate(str(i + 1) if numbered else label[i], (t, e),
                        textcoords="offset points", xytext=(4 + 8 * near, 3), fontsize=7)
        front = pareto_front(pts)
        if front:
            ax.plot([pts[k][0] for k in front], [pts[k][1] for k in front], "-", color="C3",
                    lw=1.2, zorder=0, label="non-dominated " + (
                        "points (means)" if any(r.get("runs", 1) > 1 for r in rows) else "runs"))
            ax.plot([pts[k][0] for k in front], [pts[k][1] for k in front], "o", color="C3",
                    ms=8, mfc="none")
        ref = spec.get("reference")
        if ref:
            ax.axhline(ref[1], color="0.5", ls="--", lw=0.8, label=ref[0])
        for i in failed:           # a failed run: its wall time, drawn at the top edge
            t = rows[i]["wall_time_s"]
            ax.plot(t, 0.97, "x", color="C1", ms=8, transform=ax.get_xaxis_transform())
            ax.annotate((str(i + 1) if numbered else label[i]) + " (failed)", (t, 0.97),
                        xycoords=ax.get_xaxis_transform(), textcoords="offset points",
                        xytext=(4, -10), fontsize=7, color="C1")
        if pts and max(p[0] for p in pts) > 5 * min(p[0] for p in pts) > 0:
            _plain_log_axis(ax)
        ax.set_xlabel("wall time of the run [s]")
        ax.set_ylabel(spec["label"])
        ax.grid(alpha=0.3)
        if front or ref:
            ax.legend(fontsize=8, loc="best")
        if not pts:
            ax.text(0.5, 0.5, "no finished run with this error", ha="center",
                    transform=ax.transAxes, color="0.4")
    if numbered:
        key = "\n".join(f"{i + 1:>3}  {label[i]}" + ("" if rows[i]["status"] == "finished"
                                                      else " (failed)") for i in shown)
        axs[0][-1].text(1.03, 1.0, key, transform=axs[0][-1].transAxes, va="top",
                        ha="left", fontsize=7, family="monospace")
    reps = [rows[i].get("runs", 1) for i in shown]
    what = f"{len(shown)} runs" if max(reps, default=1) <= 1 else \
        f"{len(shown)} points, the mean +- sd of " + \
        (f"{min(reps)}" if min(reps) == max(reps) else f"{min(reps)}-{max(reps)}") + " runs each"
    fig.suptitle(f"{scene_name}: error against wall time ({what})")
    save_figure(fig, path)


def plot_convergence(path: str, scene_name: str, rows: list, axes_spec: list,
                     vary_keys: list, defaults=None):
    """Error against dx, one panel per error axis, one line per combination of the other
    varied settings (the same colour in every panel)."""
    from app.plots import plt, save_figure
    others = [k for k in vary_keys if k != "dx"]
    done = [r for r in rows if r["status"] == "finished"]
    keys = sorted({tuple((k, r.get(k)) for k in others) for r in done},
                  key=lambda kk: [str(v) for _, v in kk])
    if defaults is not None:      # the defaults' line first
        keys.sort(key=lambda kk: _short_label(dict(kk), others, defaults) != "defaults")
    n = len(axes_spec)
    many = len(keys) > 6
    fig, axs = plt.subplots(1, n, figsize=(6.5 * n + (2.8 if many else 0), 5), squeeze=False)
    for ax, spec in zip(axs[0], axes_spec):
        drawn = False
        for gi, key in enumerate(keys):
            pts = sorted((float(r["dx"]), _error_value(r, spec), _error_spread(r, spec))
                         for r in done if tuple((k, r.get(k)) for k in others) == key
                         and _error_value(r, spec) is not None)
            lab = _short_label(dict(key), others, defaults) if defaults is not None \
                else (",".join(f"{k}={v}" for k, v in key) or "runs")
            col, mk = _style(gi)
            ax.plot([p[0] for p in pts], [p[1] for p in pts], "-", marker=mk, color=col,
                    label=lab, ms=6)
            if any(p[2] > 0 for p in pts):        # the runs' spread at each point
                ax.errorbar([p[0] for p in pts], [p[1] for p in pts],
                            yerr=[p[2] for p in pts], fmt="none", ecolor=col,
                            elinewidth=0.8, capsize=3)
            drawn = drawn or bool(pts)
        ref = spec.get("reference")
        if ref:
            ax.axhline(ref[1], color="0.5", ls="--", lw=0.8, label=ref[0])
        ax.set_xlabel("particle spacing dx [m]")
        ax.set_ylabel(spec["label"])
        ax.invert_xaxis()           # finer to the right
        ax.grid(alpha=0.3)
        if not drawn:
            ax.text(0.5, 0.5, "no finished run with this error", ha="center",
                    transform=ax.transAxes, color="0.4")
    last = axs[0][-1]
    if keys or any(s.get("reference") for s in axes_spec):
        if many:
            last.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0))
        else:
            last.legend(fontsize=8, loc="best")
    fig.suptitle(f"{scene_name}: error against particle spacing")
    save_figure(fig, path)


# ------------------------------------------------------------------ the sweep
def source_root() -> str:
    return os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def run_sweep(scene, vary: dict, sets: dict, out: str, jobs: int = 1, scheduler=None,
              config: dict | None = None, threads: int = 1, arch: str = "cpu",
              timeout: float | None = None, keep_failed: bool = False, error_key=None,
              log=print, task_fn=None, repeat: int = 1) -> dict:
    """Plan, run what is not done yet, write sweep.csv and the plots (and, with repeat > 1,
    sweep_points.csv).  Returns {"tasks", "ran", "reused", "columns", "rows", "csv",
    "plots", "points"}.  Raises SettingError (before anything runs) for a bad grid."""
    vary, sets = repeat_grid(vary, sets, repeat)
    tasks = plan(scene, vary, sets, config)
    out = os.path.abspath(out)
    runs_dir = os.path.join(out, "runs")
    os.makedirs(runs_dir, exist_ok=True)
    scene_arg = getattr(scene, "source_path", None) or scene.name
    records, todo = {}, []
    for t in tasks:
        t["out"] = os.path.join(runs_dir, t["name"])
        rec = reusable(t["out"], t["settings"], keep_failed=keep_failed,
                       defaults=scene.defaults())
        if rec is not None:
            records[t["name"]] = rec
        else:
            todo.append({"name": t["name"], "scene": scene_arg, "out": t["out"],
                         "overrides": t["overrides"], "threads": threads, "arch": arch,
                         "timeout": timeout, "source_root": source_root(),
                         "resume": resumable(t["out"], t["settings"], scene.defaults())})
    from app.output import write_yaml
    write_yaml(os.path.join(out, "sweep.yaml"), {
        "scene": scene.name, "vary": {k: [format_value(x) for x in v] for k, v in vary.items()},
        "set": {k: format_value(v) for k, v in sets.items()}, "runs": len(tasks),
        "executor": f"dask {scheduler}" if scheduler else f"local, {jobs} jobs",
        "repeat": repeat, "threads_per_run": threads, "command": " ".join(sys.argv)})
    log(f"sweep {scene.name}: {len(tasks)} run{'s' if len(tasks) != 1 else ''}, "
        f"{len(records)} already done, "
        f"{len(todo)} to run" + (f" on {scheduler}" if scheduler and todo else
                                 f" ({jobs} at a time)" if todo else ""))
    ran = 0
    if todo:
        ex = DaskExecutor(scheduler) if scheduler else LocalExecutor(jobs)
        try:
            for k, (t, rec) in enumerate(ex.map_unordered(task_fn or run_task, todo), 1):
                records[t["name"]] = rec
                ran += 1
                sm = rec.get("summary") or {}
                st = sm.get("status") or f"failed (exit {rec.get('rc')})"
                log(f"[{k}/{len(todo)}] {t['name']}: {st}, {rec['process_time_s']:.0f} s"
                    + _brief(scene.name, sm))
        finally:
            ex.close()
    columns, rows = build_rows(scene.name, tasks, records, list(vary),
                               extra_columns=[error_key] if error_key else ())
    csv_path, plots, points = write_outputs(out, scene.name, columns, rows, list(vary),
                                            error_key)
    n_fail = sum(r["status"] != "finished" for r in rows)
    log(f"wrote {csv_path}" + (f", {', '.join(plots)}" if plots else " (no error axis: no plots)")
        + f": {len(rows) - n_fail} finished, {n_fail} failed")
    return {"tasks": tasks, "ran": ran, "reused": len(tasks) - ran, "columns": columns,
            "rows": rows, "csv": csv_path, "plots": plots, "points": points}


# ------------------------------------------------------------------ repeated runs of a point
# the numeric columns a point's runs are summarised by (with the scene's error columns)
POINT_STATS = ["steps", "wall_time_s", "process_time_s", "mean_cg_iterations",
               "particle_steps_per_s"]


def _float_or_none(v):
    if v is None or v == "":
        return None
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def point_setting_columns(columns: list, vary_keys: list) -> list:
    """The columns that name a grid point: the settings, less the seed of its repeats."""
    return [c for c in columns if c in set(KNOBS) | set(vary_keys) and c != REPEAT_KEY]


def group_points(rows: list, columns: list, vary_keys: list) -> list:
    """The rows of one grid point together: rows that differ only in the seed.  Returns
    [{"settings": {column: value}, "rows": [...]}] in the order the points first appear."""
    setting_cols = point_setting_columns(columns, vary_keys)
    groups, index = [], {}
    for r in rows:
        key = tuple(str(r.get(c)) for c in setting_cols)
        if key not in index:
            index[key] = len(groups)
            groups.append({"settings": {c: r.get(c) for c in setting_cols}, "rows": []})
        groups[index[key]]["rows"].append(r)
    return groups


def summarise_points(groups: list, stat_keys: list) -> list:
    """One row per grid point over its finished runs: each of stat_keys as its mean (under
    its own name), its sample standard deviation (KEY_sd, 0 for one run), least (KEY_min)
    and largest (KEY_max); `runs` the point's runs, `finished` how many finished.  status
    "finished" when at least one did."""
    out = []
    for g in groups:
        done = [r for r in g["rows"] if r.get("status") == "finished"]
        names = [str(r["run"]) for r in g["rows"]]
        label = names[0].rsplit(f",{REPEAT_KEY}=", 1)[0] if names else ""
        if label.startswith(f"{REPEAT_KEY}="):      # only the seed was varied
            label = "base"
        p = {**g["settings"], "run": label, "runs": len(g["rows"]), "finished": len(done),
             "status": "finished" if done else "failed",
             "error": "; ".join(sorted({str(r.get("error")) for r in g["rows"]
                                        if r.get("status") != "finished" and r.get("error")}))}
        for k in stat_keys:
            vals = [v for v in (_float_or_none(r.get(k)) for r in done) if v is not None]
            if not vals:
                p[k] = p[k + "_sd"] = p[k + "_min"] = p[k + "_max"] = None
                continue
            mean = sum(vals) / len(vals)
            sd = math.sqrt(sum((v - mean) ** 2 for v in vals) / (len(vals) - 1)) \
                if len(vals) > 1 else 0.0
            p.update({k: mean, k + "_sd": sd, k + "_min": min(vals), k + "_max": max(vals)})
        out.append(p)
    return out


def write_outputs(out, scene_name, columns, rows, vary_keys, error_key=None, defaults=None):
    """sweep.csv and, where the scene has an error axis, pareto.png and convergence.png;
    where a grid point has repeated runs also sweep_points.csv, and the plots show the
    points' means with their spread.  Returns (csv path, plot names, point rows or None)."""
    csv_path = os.path.join(out, "sweep.csv")
    write_csv(csv_path, columns, rows)
    axes = list(headline(scene_name)["plot"])
    if error_key:
        axes = [a for a in axes if a["key"] == error_key] or \
            [{"key": error_key, "label": error_key, "scale": 1.0}]
    point_keys = [k for k in vary_keys if k != REPEAT_KEY]
    stat_keys = POINT_STATS + [c for c in columns if c in headline(scene_name)["columns"]
                               or c == error_key]
    points = None
    shown, shown_keys = rows, vary_keys
    groups = group_points(rows, columns, point_keys)
    if any(len(g["rows"]) > 1 for g in groups):
        points = summarise_points(groups, stat_keys)
        pcols = ["run", "status", "runs", "finished", "error"] + \
            point_setting_columns(columns, point_keys) + \
            [f"{k}{s}" for k in stat_keys for s in ("", "_sd", "_min", "_max")]
        write_csv(os.path.join(out, "sweep_points.csv"), pcols, points)
        shown, shown_keys = points, point_keys
    plots = []
    if axes:
        plot_pareto(os.path.join(out, "pareto.png"), scene_name, shown, axes, shown_keys,
                    defaults)
        plot_convergence(os.path.join(out, "convergence.png"), scene_name, shown, axes,
                         shown_keys, defaults)
        plots = ["pareto.png", "convergence.png"]
    return csv_path, plots, points


def _read_cell(v: str):
    if v == "":
        return None
    try:
        return int(v)
    except ValueError:
        pass
    try:
        return float(v)
    except ValueError:
        return v


def _stored_settings(sweep_dir: str, run: str) -> dict:
    """The settings in a sweep run's config.yaml ({} where there is none)."""
    try:
        with open(os.path.join(sweep_dir, "runs", run, "config.yaml")) as f:
            return (yaml.safe_load(f) or {}).get("settings") or {}
    except (OSError, yaml.YAMLError):
        return {}


def merge_sweeps(scene, dirs: list, out: str, error_key=None, log=print) -> dict:
    """One table and one pair of plots from several sweep folders (runs nothing): the rows of
    each DIR/sweep.csv, the run named DIR/RUN, a run of the same settings listed once.  The
    labels name the settings that differ from the scene's defaults."""
    out = os.path.abspath(out)
    columns, rows, vary_keys, seen = [], [], [], set()
    setting_cols = set(KNOBS)
    scene_settings = set(scene.resolve())
    for d in dirs:
        d = os.path.abspath(d)
        if d == out:
            raise SettingError(f"--merge: the output folder {out} is one of the sweeps")
        path = os.path.join(d, "sweep.csv")
        if not os.path.exists(path):
            raise SettingError(f"--merge: {d} holds no sweep.csv")
        try:
            with open(os.path.join(d, "sweep.yaml")) as f:
                keys = list((yaml.safe_load(f) or {}).get("vary") or {})
        except OSError:
            keys = []
        for k in keys:
            if k not in vary_keys:
                vary_keys.append(k)
            setting_cols.add(k)
        with open(path, newline="") as f:
            rd = csv.DictReader(f)
            for c in rd.fieldnames or []:
                if c not in columns:
                    columns.append(c)
                # a setting column beyond the knobs was varied by some sweep (a merged
                # folder has no sweep.yaml to say so): without it its runs would read as
                # the same settings as others' and be dropped
                if c in scene_settings and c not in setting_cols:
                    setting_cols.add(c)
                    if c not in vary_keys:
                        vary_keys.append(c)
            for r in rd:
                ident = tuple(sorted((k, v) for k, v in r.items() if k in setting_cols))
                if ident in seen:
                    continue
                seen.add(ident)
                row = {k: (v if k in setting_cols or k in ("run", "status", "error")
                           else _read_cell(v)) for k, v in r.items()}
                row["run"] = f"{os.path.basename(d)}/{r['run']}"
                row["_dir"] = d
                rows.append(row)
    if "dx" not in vary_keys:
        vary_keys.insert(0, "dx")
    # the settings columns together, after run/status/error
    lead = ["run", "status", "error"] + vary_keys + [k for k in KNOBS if k not in vary_keys]
    columns = [c for c in lead if c in columns or c in vary_keys] + \
        [c for c in columns if c not in lead]
    for r in rows:
        missing = [k for k in vary_keys if r.get(k) is None]
        if missing:        # a setting another sweep varied: this run's own value
            stored = _stored_settings(r.pop("_dir"), r["run"].split("/", 1)[1])
            for k in missing:
                r[k] = format_value(stored[k]) if k in stored else None
        r.pop("_dir", None)
    os.makedirs(out, exist_ok=True)
    csv_path, plots, _ = write_outputs(out, scene.name, columns, rows, vary_keys, error_key,
                                       defaults=scene.resolve())
    log(f"wrote {csv_path}" + (f", {', '.join(plots)}" if plots else "")
        + f": {len(rows)} runs from {len(dirs)} sweeps")
    return {"columns": columns, "rows": rows, "csv": csv_path, "plots": plots}


def _brief(scene_name, summary):
    m = summary.get("metrics") or {}
    parts = []
    for a in headline(scene_name)["plot"]:
        v = _num(m.get(a["key"]))
        if v is not None:
            parts.append(f"{a['key']} {v * a.get('scale', 1.0):.3g}")
    return (", " + ", ".join(parts)) if parts else ""


# ------------------------------------------------------------------ command line
def cmd_sweep(a):
    from app.settings import load_config, parse_sets
    from scenes import get_scene
    scene = get_scene(a.scene)
    if a.scene.endswith(".py"):
        scene.source_path = os.path.abspath(a.scene)
    if a.jobs < 1:
        raise SettingError(f"--jobs must be at least 1, got {a.jobs}")
    if a.merge:
        if a.vary or a.set or a.config or a.scheduler or a.repeat != 1:
            raise SettingError("--merge combines finished sweeps: it takes no --vary, --set, "
                               "--config, --scheduler or --repeat")
        if not a.out:
            raise SettingError("--merge needs --out (the folder of the combined table)")
        merge_sweeps(scene, a.merge, a.out, error_key=a.error)
        return 0
    vary = parse_vary(a.vary)
    res = run_sweep(scene, vary, parse_sets(a.set), a.out or os.path.join("sweeps", scene.name),
                    jobs=a.jobs, scheduler=a.scheduler, config=load_config(a.config),
                    threads=a.threads, arch=a.arch, timeout=a.timeout,
                    keep_failed=a.keep_failed, error_key=a.error, repeat=a.repeat)
    return 0 if all(r["status"] == "finished" for r in res["rows"]) or a.allow_failed else 1


def add_sweep_parser(sub):
    w = sub.add_parser("sweep", help="run a grid of settings; table and plots of error "
                       "against cost", description=__doc__.split("\n\n")[0],
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    w.add_argument("scene", help="scene name (isph scenes) or a path to a scene .py file")
    w.add_argument("--vary", action="append", metavar="KEY=V1,V2,...",
                   help="a setting and its values (YAML each; repeat for a grid)")
    w.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="a setting fixed for every run (YAML value)")
    w.add_argument("--config", metavar="FILE.yaml", help="settings file for every run")
    w.add_argument("--out", metavar="DIR", help="sweep folder (default sweeps/SCENE)")
    w.add_argument("--repeat", type=int, default=1, metavar="N",
                   help="runs of every grid point, differing only at round-off (a start "
                   "displaced by sd perturbation dx, 1e-6 unless --set; seed k for run k); "
                   "sweep_points.csv and the plots give each point's mean and spread")
    w.add_argument("--jobs", type=int, default=1, help="runs at a time on this machine")
    w.add_argument("--threads", type=int, default=1, help="Taichi CPU threads per run")
    w.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on a Dask distributed cluster (e.g. tcp://host:8786)")
    w.add_argument("--arch", default="cpu", choices=["cpu", "cuda", "gpu", "vulkan"])
    w.add_argument("--timeout", type=float, default=None, metavar="S",
                   help="kill a run after S seconds (recorded as failed)")
    w.add_argument("--keep-failed", action="store_true",
                   help="do not rerun a run that failed (blew up) before")
    w.add_argument("--error", metavar="METRIC",
                   help="plot this metric instead of the scene's headline errors")
    w.add_argument("--merge", nargs="+", metavar="SWEEP_DIR",
                   help="run nothing: combine these sweeps' tables into --out (sweep.csv and "
                   "the plots, labelled by the settings that differ from the defaults)")
    w.add_argument("--allow-failed", action="store_true",
                   help="exit 0 even when some runs failed")
    w.set_defaults(fn=cmd_sweep)
    return w
