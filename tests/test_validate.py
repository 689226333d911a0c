"""isph validate: N runs a case that differ at round-off level, their statistics, reuse."""
import json
import os

import numpy as np
import pytest


def test_statistics():
    from app.validate import statistics
    st = statistics([1.0, 2.0, None, 4.0])
    assert st["n"] == 3 and st["mean"] == pytest.approx(7 / 3)
    assert st["sd"] == pytest.approx(np.std([1.0, 2.0, 4.0], ddof=1))
    assert (st["min"], st["max"]) == (1.0, 4.0)
    assert statistics([None])["mean"] is None


def test_perturbation_moves_fluid_only():
    from app.runner import perturb_fluid
    from scenes import get_scene
    sc = get_scene("hydrostatic")
    s = sc.resolve({"dx": 0.05})
    a, b = sc.create_particles(s), sc.create_particles(s)
    perturb_fluid(b, 1e-6, 3)
    f = a.kind == 0
    d = b.x - a.x
    assert np.all(d[~f] == 0.0)
    assert 0.3e-6 * s["dx"] < np.std(d[f]) < 3e-6 * s["dx"]
    c = sc.create_particles(s)
    perturb_fluid(c, 1e-6, 3)
    assert np.array_equal(b.x, c.x)             # the seed decides


@pytest.mark.slow
def test_validate_two_cases_and_reuse(tmp_path, capsys):
    from app.cli import main
    out = str(tmp_path / "val")
    args = ["validate", "--cases", "hydrostatic,martin_moyce", "--repeat", "2", "--set",
            "t_end=0.03", "--out", out]
    assert main(args) == 0
    r = json.load(open(os.path.join(out, "validation.json")))
    assert r["repeat"] == 2 and set(r["cases"]) == {"hydrostatic", "martin_moyce"}
    hs = r["cases"]["hydrostatic"]
    assert [x["status"] for x in hs["runs"]] == ["finished", "finished"]
    m = hs["measures"]["pressure_rms_error"]
    assert m["n"] == 2 and len(m["values"]) == 2 and 0.0 < m["mean"] < 10.0   # per cent
    seeds = []
    for k in range(2):
        import yaml
        cfg = yaml.safe_load(open(os.path.join(out, "runs", "hydrostatic", f"r{k}", "config.yaml")))
        seeds.append((cfg["settings"]["seed"], cfg["settings"]["perturbation"]))
    assert seeds == [(0, 1e-6), (1, 1e-6)]
    md = open(os.path.join(out, "validation.md")).read()
    assert "| measure | unit | mean | sd |" in md and "Martin & Moyce" in md
    capsys.readouterr()
    assert main(args) == 0                      # the second time nothing runs
    assert "4 already done, 0 to run" in capsys.readouterr().out


def test_validate_refuses_an_unknown_case(tmp_path):
    from app.cli import main
    assert main(["validate", "--cases", "nope", "--out", str(tmp_path / "v")]) == 2


def test_runs_start_longest_first():
    """The runs start in the order of their cases' measured cost (the longest first), so that
    with two jobs the sill's long runs do not start last; every case states its cost."""
    from app.validate import CASES, longest_first, plan_tasks
    for c in CASES:
        assert set(c.cost_s) == {"quick", "paper"} and min(c.cost_s.values()) > 0, c.name
    tasks = plan_tasks(CASES, "quick", 3, {}, "unused")
    order = longest_first(tasks)
    costs = [t["cost_s"] for t in order]
    assert costs == sorted(costs, reverse=True) and len(order) == len(tasks) == 12
    assert [t["case"] for t in order[:3]] == ["sill"] * 3
    assert [t["repeat"] for t in order[:3]] == [0, 1, 2]          # ties keep the plan's order
    # two jobs taking the next run as one frees: the makespan of the quick costs
    def makespan(ts, jobs=2):
        free = [0.0] * jobs
        for t in ts:
            k = free.index(min(free))
            free[k] += t["cost_s"]
        return max(free)
    assert makespan(order) < makespan(tasks)
    # Graham's bound for longest-first on 2 jobs: within (4/3 - 1/6) of the best makespan,
    # which is at least the larger of half the work and the longest run
    assert makespan(order) <= (4 / 3 - 1 / 6) * max(sum(costs) / 2, max(costs))


def test_measures_come_from_finished_runs_only():
    """A run that stopped leaves a summary with the pressure statistics of its steps up to
    the stop: the table takes no value from it (a sill run at dx 0.025 that stopped at 8 s
    had moved the tension row's mean from 11.40 % to 8.97 %)."""
    from app.validate import CASES, measure_table
    sill = next(c for c in CASES if c.name == "sill")
    done = {"status": "finished", "metrics": {"G4_rms_depth_error_m": 0.0575},
            "pressure_field": {"max_tension_share": 0.114, "mean_local_noise": 0.079}}
    stopped = {"status": "failed", "metrics": {},
               "pressure_field": {"max_tension_share": 0.065, "mean_local_noise": 0.075}}
    t = measure_table(sill.measures, [stopped, done, None])
    ten = t["pressure_field.max_tension_share"]
    assert ten["values"] == [None, pytest.approx(11.4), None] and ten["n"] == 1
    assert ten["mean"] == pytest.approx(11.4) and ten["sd"] == 0.0
    assert t["G4_rms_depth_error_m"]["mean"] == pytest.approx(0.0575)
    assert t["G20_rms_depth_error_m"]["n"] == 0 and t["G20_rms_depth_error_m"]["mean"] is None


def test_validate_threads_reach_every_run_and_the_table(tmp_path):
    """`--threads N` is each run's Taichi thread count (the sill's 25-minute target is on two
    threads), stated in validation.md's wall-time line; below 1 it is refused, naming it."""
    from app.validate import CASES, plan_tasks, validation_markdown
    from app.cli import main
    tasks = plan_tasks(CASES, "quick", 2, {}, "unused", threads=2)
    assert {t["threads"] for t in tasks} == {2}
    assert {t["threads"] for t in plan_tasks(CASES, "quick", 1, {}, "unused")} == {1}
    case = {"title": "t", "scene": "sill", "settings": {}, "measures": {}, "figures": [],
            "runs": [{"status": "finished"}], "mean_wall_time_s": 1400.0}
    r = {"quality": "paper", "repeat": 1, "git_revision": "x", "started": "now",
         "wall_time_s": 1400.0, "perturbation_dx": 1e-6, "cases": {"sill": case}}
    assert "1400 s a run (2 threads a run, 1 at a time)" in validation_markdown(
        {**r, "threads_per_run": 2, "jobs": 1})
    assert "(one thread a run)" in validation_markdown({**r, "jobs": None})
    assert main(["validate", "--threads", "0", "--out", str(tmp_path / "v")]) == 2
    assert not (tmp_path / "v").exists()


def test_observed_order_and_the_finest_check():
    from app.validate import observed_order
    # e = dx^2: order 2 between each pair; a missing or zero error gives no order
    assert observed_order([0.04, 0.02, 0.01], [16.0, 4.0, 1.0]) == pytest.approx([2.0, 2.0])
    assert observed_order([0.04, 0.02, 0.01], [1.0, None, 0.0]) == [None, None]


def test_convergence_table_from_level_results():
    from app.validate import CASES, convergence_table
    case = [c for c in CASES if c.name == "hydrostatic"][0]
    key = case.measures[0].key

    def level(mean, sd):
        return {"measures": {key: {"mean": mean, "sd": sd, "n": 3}}}
    result = {"cases": {"hydrostatic/dx=0.02": level(4.0, 0.1),
                        "hydrostatic/dx=0.01": level(2.0, 0.1),
                        "hydrostatic/dx=0.005": level(2.1, 0.1)}}
    t = convergence_table(result, [case])["hydrostatic"]
    m = t["measures"][key]
    assert t["dx"] == [0.02, 0.01, 0.005] and m["mean"] == [4.0, 2.0, 2.1]
    assert m["order"][0] == pytest.approx(1.0)
    assert m["finest_no_worse"] is True             # 0.1 above, within 2 se = 0.163
    result["cases"]["hydrostatic/dx=0.005"] = level(2.5, 0.1)
    assert convergence_table(result, [case])["hydrostatic"]["measures"][key][
        "finest_no_worse"] is False


@pytest.mark.slow
def test_convergence_study_runs_three_spacings_and_draws_the_figure(tmp_path):
    # the tank at its three spacings, one run each, for a few steps: the table, the orders
    # and the figure are written
    from app.cli import main
    out = str(tmp_path / "conv")
    assert main(["validate", "--quality", "convergence", "--cases", "hydrostatic", "--repeat",
                 "1", "--set", "t_end=0.02", "--jobs", "2", "--out", out]) == 0
    r = json.load(open(os.path.join(out, "validation.json")))
    t = r["convergence"]["hydrostatic"]
    assert t["dx"] == [0.02, 0.01, 0.005]
    m = t["measures"]["pressure_rms_error"]
    assert all(v is not None for v in m["mean"]) and len(m["order"]) == 2
    assert os.path.getsize(os.path.join(out, "convergence_hydrostatic.png")) > 5000
    md = open(os.path.join(out, "validation.md")).read()
    assert "## Convergence: hydrostatic" in md and "| finest no worse |" in md
