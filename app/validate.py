"""`isph validate`: every validation case of the project, run N times, against the experiment
and the source paper's own result.

    isph validate [--quality quick|paper|convergence] [--repeat N] [--jobs N] [--threads N] [--scheduler ADDRESS]
                  [--cases a,b] [--set key=value ...] --out DIR

Each case is a scene at the spacings of the quality asked for: `quick` (coarse, about 15
minutes on 2 cores with N = 3), `paper` (the papers' resolutions: hours here) or
`convergence` (a resolution study: each case at three spacings, the error of each measure at
each, the observed order between the two finest and a figure of error against dx). The N runs
of a case differ only at round-off level: the fluid particles start displaced by normal
random offsets of sd 1e-6 dx (`perturbation`), seed k for run k. The runs go through the
sweep's executors (local processes, --jobs at a time, or a Dask cluster with --scheduler),
each an ordinary run folder DIR/runs/CASE/rK; one that holds a finished run of the same
settings is not run again. DIR/validation.json and DIR/validation.md give, for each case
and measure, the mean, standard deviation, least and largest value over the N runs, the
experiment it is measured against and the source paper's value where it has one, the wall
time, the settings and the git revision.
"""
from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field

from scenes.base import SettingError

PERTURBATION = 1e-6      # in dx: far below any physical scale, above round-off


@dataclass
class Measure:
    key: str              # the metric's key in summary.json (metrics, or pressure_field.KEY)
    label: str
    unit: str             # "%" (a fraction shown as per cent), "% (eq. 22)", "m", "rho0 g H"
    experiment: str
    paper: float | None = None     # the source paper's own value, where it gives one
    scale: float = 1.0             # shown = value * scale


@dataclass
class Case:
    name: str
    scene: str
    title: str
    settings: dict                 # {"quick": {...}, "paper": {...}}
    measures: list = field(default_factory=list)
    # one-thread wall seconds a run, measured here at the scene's defaults ({"quick": s,
    # "paper": s}): only the order the runs start in (the longest first), never a result
    cost_s: dict = field(default_factory=dict)


PRESSURE_MEASURES = [
    Measure("pressure_field.max_tension_share", "water below -0.1 rho0 g H (largest share)",
            "%", "none: water holds no tension", scale=100.0),
    Measure("pressure_field.mean_local_noise", "pressure local noise (mean)", "rho0 g H",
            "none: 0 for a smooth field"),
]

CASES = [
    Case("hydrostatic", "hydrostatic", "Water at rest in a tank",
         {"quick": {"dx": 0.02, "t_end": 2.0}, "paper": {"dx": 0.01, "t_end": 2.0}},
         [Measure("pressure_rms_error", "interior pressure error (RMS of rho0 g H)", "%",
                  "exact: rho0 g (H - y)", scale=100.0),
          Measure("max_speed_run", "largest speed", "m/s", "exact: 0")] + PRESSURE_MEASURES,
         cost_s={"quick": 22, "paper": 89}),
    Case("martin_moyce", "dambreak", "Dam break on a dry bed (Martin & Moyce 1952)",
         {"quick": {}, "paper": {"dx": 0.05715 / 40}},
         [Measure("front_mean_rel_error", "surge front, mean relative error", "%",
                  "Martin & Moyce (1952), front positions", scale=100.0),
          Measure("height_mean_rel_error", "residual column at the wall, mean relative error",
                  "%", "Martin & Moyce (1952), Table 6", scale=100.0)] + PRESSURE_MEASURES,
         cost_s={"quick": 11, "paper": 65}),
    Case("ozmen2014", "ozmen2014", "Dam break over a hump, open end (Ozmen-Cagatay et al. 2014)",
         {"quick": {"dx": 0.03}, "paper": {"dx": 0.014}},
         [Measure("table1_mean_err_run", "Table 1 (profiles), mean error", "% (eq. 22)",
                  "Ozmen-Cagatay et al. (2014), 8 profile points", paper=9.24),
          Measure("table2_mean_err_run", "Table 2 (gauges), mean error", "% (eq. 22)",
                  "Ozmen-Cagatay et al. (2014), 6 gauge points", paper=12.42)]
         + PRESSURE_MEASURES, cost_s={"quick": 75, "paper": 175}),
    Case("sill", "sill", "Dam break over a sill into a pool, closed flume",
         {"quick": {"dx": 0.05, "t_end": 12.0}, "paper": {"dx": 0.025, "t_end": 40.0}},
         [Measure("G4_rms_depth_error_m", "G4 depth, RMS error", "m",
                  "measured depths (scenes/data/sill_test_gauges_G4_G20.csv)"),
          Measure("G20_rms_depth_error_m", "G20 depth, RMS error", "m",
                  "measured depths (scenes/data/sill_test_gauges_G4_G20.csv)"),
          Measure("G10_rms_depth_error_m", "G10 depth (the sill's toe), RMS error", "m",
                  "measured depths (scenes/data/sill_test_gauges_G10_G13.csv)"),
          Measure("G13_rms_depth_error_m", "G13 depth (the sill's crest), RMS error", "m",
                  "measured depths (scenes/data/sill_test_gauges_G10_G13.csv)")] + PRESSURE_MEASURES,
         cost_s={"quick": 300, "paper": 4600}),
]

QUALITY_REPEAT = {"quick": 3, "paper": 3, "convergence": 3}

# the resolution study's spacings, coarse to fine (dx halves or nearly so); the measures whose
# order is computed are the case's first (its experiment's), not the pressure field's
CONVERGENCE_LEVELS = {
    # (at dx 0.04 the tank has no interior rows for its pressure measure)
    "hydrostatic": [{"dx": 0.02, "t_end": 2.0}, {"dx": 0.01, "t_end": 2.0},
                    {"dx": 0.005, "t_end": 2.0}],
    "martin_moyce": [{"dx": 0.05715 / 10}, {"dx": 0.05715 / 20}, {"dx": 0.05715 / 40}],
    "ozmen2014": [{"dx": 0.02}, {"dx": 0.014}, {"dx": 0.01}],
    "sill": [{"dx": 0.1, "t_end": 40.0}, {"dx": 0.05, "t_end": 40.0},
             {"dx": 0.025, "t_end": 40.0}],
}
# one-thread seconds a run at each level (the longest first), from the quick and paper costs
CONVERGENCE_COST_S = {"hydrostatic": [22, 89, 400], "martin_moyce": [4, 11, 65],
                      "ozmen2014": [100, 175, 480], "sill": [400, 1200, 4600]}


def convergence_cases(cases):
    """Each case as one pseudo-case a spacing, named CASE/dx=DX (its runs under
    runs/CASE/dx=DX/rK)."""
    out = []
    for c in cases:
        for level, cost in zip(CONVERGENCE_LEVELS[c.name], CONVERGENCE_COST_S[c.name]):
            out.append(Case(f"{c.name}/dx={level['dx']:.6g}", c.scene, c.title,
                            {"convergence": dict(level)}, c.measures,
                            cost_s={"convergence": cost}))
    return out


def observed_order(dx, err):
    """p of err ~ dx^p between successive spacings: log(e1/e2)/log(dx1/dx2), None where an
    error is missing or not positive."""
    out = []
    for (d1, e1), (d2, e2) in zip(zip(dx, err), zip(dx[1:], err[1:])):
        if e1 is None or e2 is None or e1 <= 0 or e2 <= 0 or d1 == d2:
            out.append(None)
        else:
            out.append(math.log(e1 / e2) / math.log(d1 / d2))
    return out


def convergence_table(result: dict, cases) -> dict:
    """{case: {"dx": [...], "measures": {key: {"label", "unit", "mean": [...], "sd": [...],
    "n": [...], "order": [...], "finest_no_worse": bool or None}}}} from the pseudo-cases'
    results.  finest_no_worse: the finest spacing's mean no larger than the middle one's
    beyond twice the standard error of their difference."""
    table = {}
    for c in cases:
        levels = CONVERGENCE_LEVELS[c.name]
        names = [f"{c.name}/dx={lv['dx']:.6g}" for lv in levels]
        got = [result["cases"].get(n) for n in names]
        dx = [lv["dx"] for lv in levels]
        meas = {}
        for m in c.measures:
            rows = [(g or {}).get("measures", {}).get(m.key, {}) for g in got]
            mean = [r.get("mean") for r in rows]
            sd = [r.get("sd") for r in rows]
            n = [r.get("n") or 0 for r in rows]
            ok = None
            if len(mean) >= 2 and mean[-1] is not None and mean[-2] is not None:
                se = math.sqrt(sum((sd[k] or 0.0) ** 2 / max(n[k], 1) for k in (-1, -2)))
                ok = mean[-1] - mean[-2] <= 2.0 * se
            meas[m.key] = {"label": m.label, "unit": m.unit, "mean": mean, "sd": sd, "n": n,
                           "order": observed_order(dx, mean), "finest_no_worse": ok}
        table[c.name] = {"dx": dx, "measures": meas}
    return table


def plot_convergence(table: dict, out_dir: str) -> list:
    """convergence_CASE.png: each of the case's experiment measures against dx (log-log),
    the means with +- one standard deviation."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    files = []
    for name, t in table.items():
        keys = [k for k in t["measures"] if not k.startswith("pressure_field.")]
        if not keys:
            continue
        fig, ax = plt.subplots(figsize=(6, 4))
        for k in keys:
            m = t["measures"][k]
            pts = [(d, e, s or 0.0) for d, e, s in zip(t["dx"], m["mean"], m["sd"])
                   if e is not None and e > 0]
            if pts:
                d, e, s = zip(*pts)
                ax.errorbar(d, e, yerr=s, marker="o", capsize=3, label=f"{m['label']} [{m['unit']}]")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("dx [m]")
        ax.set_ylabel("error")
        ax.set_title(f"{name}: error against dx (mean +- sd)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
        fig.tight_layout()
        f = f"convergence_{name}.png"
        fig.savefig(os.path.join(out_dir, f), dpi=120)
        plt.close(fig)
        files.append(f)
    return files


def case_names():
    return [c.name for c in CASES]


def select_cases(names):
    if not names:
        return list(CASES)
    known = {c.name: c for c in CASES}
    bad = [n for n in names if n not in known]
    if bad:
        raise SettingError(f"--cases: unknown case {bad[0]!r} (known: {', '.join(known)})")
    return [known[n] for n in names]


def metric_value(summary: dict, key: str):
    """A measure's value from a run's summary.json (None where it has none)."""
    if summary is None:
        return None
    if key.startswith("pressure_field."):
        v = (summary.get("pressure_field") or {}).get(key.split(".", 1)[1])
    else:
        v = (summary.get("metrics") or {}).get(key)
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None


def statistics(values):
    """mean, sample standard deviation, least, largest, n of the values that exist."""
    v = [x for x in values if x is not None and math.isfinite(x)]
    if not v:
        return {"n": 0, "mean": None, "sd": None, "min": None, "max": None}
    m = sum(v) / len(v)
    sd = math.sqrt(sum((x - m) ** 2 for x in v) / (len(v) - 1)) if len(v) > 1 else 0.0
    return {"n": len(v), "mean": m, "sd": sd, "min": min(v), "max": max(v)}


def measure_table(measures, summaries) -> dict:
    """Each measure's values (one per run, None where a run has none) and their statistics,
    over the finished runs only: a run that stopped (blew up, failed) has a summary with the
    pressure statistics of its steps up to the stop, which are not a result."""
    meas = {}
    for m in measures:
        vals = [metric_value(s, m.key) if (s or {}).get("status") == "finished" else None
                for s in summaries]
        vals = [None if v is None else v * m.scale for v in vals]
        meas[m.key] = {"label": m.label, "unit": m.unit, "experiment": m.experiment,
                       "paper": m.paper, "values": vals, **statistics(vals)}
    return meas


def plan_tasks(cases, quality: str, repeat: int, sets: dict, out: str, threads: int = 1):
    """One task per case and repeat, each resolved by its scene first (a bad setting stops
    the validation before any run); each run on `threads` Taichi CPU threads."""
    from scenes import get_scene
    from app.sweep import source_root
    tasks = []
    for case in cases:
        scene = get_scene(case.scene)
        for k in range(repeat):
            over = {**case.settings[quality], **sets, "perturbation": PERTURBATION, "seed": k}
            try:
                s = scene.resolve(over)
            except SettingError as e:
                raise SettingError(f"case {case.name}: {e}") from None
            tasks.append({"name": f"{case.name}/r{k}", "case": case.name, "repeat": k,
                          "scene": case.scene, "overrides": over, "settings": s,
                          "out": os.path.join(out, "runs", case.name, f"r{k}"),
                          "threads": threads, "source_root": source_root(),
                          "cost_s": case.cost_s.get(quality, 0.0)})
    return tasks


def longest_first(tasks):
    """The runs in the order they start: the longest expected first (each case's measured
    cost_s), so that with --jobs N the long runs do not start last behind the short ones
    (longest-processing-time-first: the makespan within 4/3 of the best order); ties keep
    the plan's order."""
    return sorted(tasks, key=lambda t: -float(t.get("cost_s") or 0.0))


def run_validation(quality="quick", repeat=None, jobs=1, scheduler=None, cases=None,
                   sets=None, out="validation", log=print, threads=1) -> dict:
    from app.output import write_json
    from app.runner import git_revision
    from app.sweep import DaskExecutor, LocalExecutor, resumable, reusable, run_task
    from scenes import get_scene
    if quality not in QUALITY_REPEAT:
        raise SettingError(f"--quality must be one of {', '.join(QUALITY_REPEAT)}, "
                           f"got {quality!r}")
    repeat = QUALITY_REPEAT[quality] if repeat is None else int(repeat)
    if repeat < 1:
        raise SettingError(f"--repeat must be at least 1, got {repeat}")
    if int(threads) < 1:
        raise SettingError(f"--threads must be at least 1, got {threads}")
    base_cases = select_cases(cases)
    chosen = convergence_cases(base_cases) if quality == "convergence" else base_cases
    tasks = plan_tasks(chosen, quality, repeat, sets or {}, out, threads=int(threads))
    os.makedirs(out, exist_ok=True)
    t0 = time.time()
    records, todo = {}, []
    for t in tasks:
        defaults = get_scene(t["scene"]).defaults()
        rec = reusable(t["out"], t["settings"], defaults=defaults)
        if rec is not None:
            records[t["name"]] = rec
        else:
            t["resume"] = resumable(t["out"], t["settings"], defaults)
            todo.append(t)
    resumed = sum(1 for t in todo if t["resume"])
    log(f"isph validate ({quality}): {len(chosen)} cases x {repeat} runs, "
        f"{len(tasks) - len(todo)} already done, {len(todo)} to run"
        + (f" ({resumed} from their checkpoints)" if resumed else ""))
    if todo:
        ex = DaskExecutor(scheduler) if scheduler else LocalExecutor(jobs)
        try:
            for t, rec in ex.map_unordered(run_task, longest_first(todo)):
                records[t["name"]] = rec
                s = rec.get("summary") or {}
                log(f"  {t['name']}: {s.get('status', 'no result')} "
                    f"({s.get('wall_time_s', float('nan')):.0f} s)")
        finally:
            ex.close()
    result = {"quality": quality, "repeat": repeat, "perturbation_dx": PERTURBATION,
              "threads_per_run": int(threads), "jobs": None if scheduler else int(jobs),
              "git_revision": git_revision(), "started": time.strftime(
                  "%Y-%m-%d %H:%M:%S", time.localtime(t0)),
              "wall_time_s": time.time() - t0, "cases": {}}
    ok = True
    for case in chosen:
        mine = [t for t in tasks if t["case"] == case.name]
        summaries = [(records.get(t["name"]) or {}).get("summary") for t in mine]
        runs = []
        for t, s in zip(mine, summaries):
            status = (s or {}).get("status", "no result")
            ok &= status == "finished"
            runs.append({"dir": os.path.relpath(t["out"], out), "status": status,
                         "wall_time_s": (s or {}).get("wall_time_s"),
                         "steps": (s or {}).get("steps"), "seed": t["repeat"]})
        meas = measure_table(case.measures, summaries)
        walls = [r["wall_time_s"] for r in runs
                 if r["wall_time_s"] is not None and r["status"] == "finished"]
        # the figures of the first finished run (r0's where it finished)
        shown = next((r["dir"] for r in runs if r["status"] == "finished"),
                     os.path.join("runs", case.name, "r0"))
        first = os.path.join(out, shown)
        figs = sorted(f for f in os.listdir(first) if f.endswith(".png")) \
            if os.path.isdir(first) else []
        result["cases"][case.name] = {
            "title": case.title, "scene": case.scene,
            "settings": {**case.settings[quality], **(sets or {})},
            "runs": runs, "measures": meas, "mean_wall_time_s": statistics(walls)["mean"],
            "figures": [os.path.join(shown, f) for f in figs]}
    result["all_finished"] = ok
    if quality == "convergence":
        result["convergence"] = convergence_table(result, base_cases)
        result["convergence_figures"] = plot_convergence(result["convergence"], out)
    write_json(os.path.join(out, "validation.json"), result)
    from app.output import atomic_write_text
    atomic_write_text(os.path.join(out, "validation.md"), validation_markdown(result))
    return result


def _f(v, unit):
    if v is None:
        return "-"
    if unit == "m":
        return f"{v:.4f}"
    if unit == "m/s":
        return f"{v:.3f}"
    return f"{v:.3f}" if unit == "rho0 g H" else f"{v:.2f}"


def validation_markdown(r: dict) -> str:
    L = [f"# Validation ({r['quality']}, {r['repeat']} runs a case)", "",
         f"`isph validate --quality {r['quality']} --repeat {r['repeat']}` at git revision "
         f"{r['git_revision']}, started {r['started']}, {r['wall_time_s']:.0f} s in all. The runs "
         f"of a case differ only by a random displacement of sd {r['perturbation_dx']:g} dx of "
         f"the fluid particles at the start (seed = the run's number): the spread is what "
         f"round-off alone does.", ""]
    for name, c in r["cases"].items():
        L += [f"## {c['title']} (`{name}`: scene `{c['scene']}`)", ""]
        sets = ", ".join(f"{k} = {v:g}" if isinstance(v, float) else f"{k} = {v}"
                         for k, v in c["settings"].items()) or "the scene's defaults"
        done = sum(1 for x in c["runs"] if x["status"] == "finished")
        wt = c["mean_wall_time_s"]
        nt = r.get("threads_per_run", 1)
        jobs = r.get("jobs")
        L.append(f"Settings: {sets}. Runs finished: {done} of {len(c['runs'])}; wall time "
                 f"{'-' if wt is None else f'{wt:.0f} s'} a run "
                 f"({'one thread' if nt == 1 else f'{nt} threads'} a run"
                 f"{'' if jobs is None else f', {jobs} at a time'}).")
        L += ["", "| measure | unit | mean | sd | least | largest | against | the paper's |",
              "|---|---|---|---|---|---|---|---|"]
        for key, m in c["measures"].items():
            u = m["unit"]
            L.append(f"| {m['label']} | {u} | {_f(m['mean'], u)} | {_f(m['sd'], u)} | "
                     f"{_f(m['min'], u)} | {_f(m['max'], u)} | {m['experiment']} | "
                     f"{'-' if m['paper'] is None else _f(m['paper'], u)} |")
        if c["figures"]:
            L += [""] + [f"![{os.path.basename(f)}]({f})" for f in c["figures"]]
        L.append("")
    for name, t in (r.get("convergence") or {}).items():
        L += [f"## Convergence: {name}", "",
              "Each measure's mean +- sd at each dx; the observed order p (error ~ dx^p) "
              "between successive spacings; whether the finest spacing's error is no larger "
              "than the middle one's beyond twice the standard error of their difference.", "",
              "| measure | unit | " + " | ".join(f"dx {d:.4g}" for d in t["dx"]) +
              " | order | finest no worse |", "|---|---|" + "---|" * len(t["dx"]) + "---|---|"]
        for key, m in t["measures"].items():
            u = m["unit"]
            cells = [f"{_f(e, u)} +- {_f(s, u)}" for e, s in zip(m["mean"], m["sd"])]
            order = ", ".join("-" if p is None else f"{p:.2f}" for p in m["order"])
            fin = {None: "-", True: "yes", False: "no"}[m["finest_no_worse"]]
            L.append(f"| {m['label']} | {u} | " + " | ".join(cells) + f" | {order} | {fin} |")
        f = f"convergence_{name}.png"
        if f in (r.get("convergence_figures") or []):
            L += ["", f"![{f}]({f})"]
        L.append("")
    return "\n".join(L)


def cmd_validate(a) -> int:
    from app.settings import parse_sets
    cases = [x for x in (a.cases or "").split(",") if x] or None
    r = run_validation(quality=a.quality, repeat=a.repeat, jobs=a.jobs, scheduler=a.scheduler,
                       cases=cases, sets=parse_sets(a.set), out=a.out,
                       threads=a.threads)
    print(f"wrote {os.path.join(a.out, 'validation.md')} and validation.json")
    return 0 if r["all_finished"] else 1


def add_validate_parser(sub):
    v = sub.add_parser("validate", help="run every validation case N times and tabulate it "
                       "against the experiments and the paper",
                       description=__doc__.split("\n\n", 2)[2] if __doc__ else None)
    v.add_argument("--quality", default="quick", choices=list(QUALITY_REPEAT),
                   help="quick: coarse spacings (about 15 min on 2 cores); paper: the papers' "
                   "resolutions (hours); convergence: each case at three spacings, the "
                   "observed order and a figure of error against dx")
    v.add_argument("--repeat", type=int, default=None, help="runs a case (default 3)")
    v.add_argument("--jobs", type=int, default=2, help="runs at a time on this machine")
    v.add_argument("--threads", type=int, default=1,
                   help="Taichi CPU threads a run (default 1; a run's wall time is timed at it)")
    v.add_argument("--scheduler", metavar="ADDRESS", help="a Dask scheduler to run them on")
    v.add_argument("--cases", metavar="A,B", help=f"only these cases ({', '.join(case_names())})")
    v.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="a setting for every case's runs (e.g. t_end for a trial)")
    v.add_argument("--out", required=True, metavar="DIR", help="the validation folder")
    v.set_defaults(fn=cmd_validate)
    return v
