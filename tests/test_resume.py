"""Runs survive interruption: SIGINT/SIGTERM write a checkpoint, a killed run resumes from its
last periodic checkpoint, and the continued run matches an uninterrupted one.

Tolerance: with one CPU thread the step is deterministic, so a resumed run must reproduce the
uninterrupted run's log, gauges, probes and final particles to 1e-12 (it does so exactly).
With several threads, atomic cell insertion reorders sums and runs differ at round-off."""
import csv
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

ISPH = [sys.executable, "-m", "app.cli"]
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# Courant 0.1 (the dam break's default, pinned: at 0.4 the run to 0.1 s is 82 steps, and the
# log's 50-row flushes would come after the times the tests wait for)
SETS = ["--set", "t_end=0.1", "--set", "output_interval=0.02", "--set", "courant=0.1",
        "--threads", "1", "--quiet"]
TOL = 1e-12


def isph(*args, **kw):
    return subprocess.run(ISPH + list(args), cwd=ROOT, capture_output=True, text=True,
                          timeout=600, **kw)


def start(*args):
    return subprocess.Popen(ISPH + list(args), cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def rows(path):
    with open(path) as f:
        return list(csv.reader(f))


def log_t(run_dir):
    """The last simulated time log.csv holds (it is flushed every 50 rows)."""
    p = os.path.join(run_dir, "log.csv")
    if not os.path.exists(p):
        return 0.0
    r = rows(p)
    try:
        return float(r[-1][1]) if len(r) > 1 else 0.0
    except (ValueError, IndexError):
        return 0.0


def wait_until(run_dir, t, proc, limit_s=300):
    t0 = time.time()
    while log_t(run_dir) < t:
        assert proc.poll() is None, f"the run ended before t = {t}: {proc.stderr.read()}"
        assert time.time() - t0 < limit_s
        time.sleep(0.1)


def assert_same_run(a, b):
    """Every numeric column of every stream, and the final particles, within TOL."""
    for name in ("log.csv", "gauges.csv", "probes.csv"):
        ra, rb = rows(os.path.join(a, name)), rows(os.path.join(b, name))
        assert ra[0] == rb[0], name
        assert len(ra) == len(rb), f"{name}: {len(ra)} rows against {len(rb)}"
        cols = [i for i, c in enumerate(ra[0]) if c != "wall_s"]
        va = np.array([[float(r[i]) for i in cols] for r in ra[1:]])
        vb = np.array([[float(r[i]) for i in cols] for r in rb[1:]])
        assert np.max(np.abs(va - vb)) <= TOL, name
    fa, fb = np.load(os.path.join(a, "final.npz")), np.load(os.path.join(b, "final.npz"))
    for k in ("x", "y", "u", "v", "p"):
        assert np.max(np.abs(fa[k] - fb[k])) <= TOL, k
    sa = sorted(os.listdir(os.path.join(a, "snapshots")))
    assert sa == sorted(os.listdir(os.path.join(b, "snapshots")))


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("ref") / "run")
    r = isph("run", "dambreak", "--out", out, *SETS)
    assert r.returncode == 0, r.stderr
    return out


@pytest.mark.slow
def test_sigint_checkpoints_and_resume_matches(reference, tmp_path):
    out = str(tmp_path / "run")
    proc = start("run", "dambreak", "--out", out, *SETS)
    wait_until(out, 0.04, proc)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "isph resume" in err
    assert os.path.exists(os.path.join(out, "checkpoint.npz"))
    assert os.path.exists(os.path.join(out, "INCOMPLETE"))     # not a result yet
    assert not os.path.exists(os.path.join(out, "summary.json"))
    t_stop = log_t(out)
    assert 0.04 <= t_stop < 0.1
    r = isph("resume", out, "--threads", "1", "--quiet")
    assert r.returncode == 0, r.stderr
    assert not os.path.exists(os.path.join(out, "INCOMPLETE"))
    assert_same_run(reference, out)


@pytest.mark.slow
def test_sweep_task_goes_on_from_an_interrupted_runs_checkpoint(reference, tmp_path):
    # isph validate / sweep: a run folder holding an interrupted run of the same settings
    # is resumed, not started again, and the result is the uninterrupted run's
    from app.sweep import resumable, run_task
    from scenes import get_scene
    out = str(tmp_path / "run")
    proc = start("run", "dambreak", "--out", out, *SETS)
    wait_until(out, 0.04, proc)
    proc.send_signal(signal.SIGINT)
    proc.communicate(timeout=120)
    sc = get_scene("dambreak")
    over = {"t_end": 0.1, "output_interval": 0.02, "courant": 0.1}
    s = sc.resolve(over)
    assert resumable(out, s, sc.defaults())
    assert not resumable(out, sc.resolve({**over, "dx": 0.004}), sc.defaults())
    assert not resumable(reference, sc.resolve(over), sc.defaults())     # finished: reused
    t_stop = log_t(out)
    rec = run_task({"name": "run", "scene": "dambreak", "out": out, "overrides": over,
                    "threads": 1, "resume": True, "source_root": ROOT})
    assert rec["rc"] == 0, rec["stderr_tail"]
    assert "resume" in rec["command"] and rec["summary"]["status"] == "finished"
    assert 0.04 <= t_stop < 0.1
    assert_same_run(reference, out)


@pytest.mark.slow
def test_killed_run_resumes_from_periodic_checkpoint(reference, tmp_path):
    """SIGKILL leaves no chance to write anything: the run goes on from the last periodic
    checkpoint, and the rows written after it are cut away."""
    out = str(tmp_path / "run")
    proc = start("run", "dambreak", "--out", out, *SETS, "--set", "checkpoint_interval=0.03")
    wait_until(out, 0.075, proc)
    proc.kill()
    proc.wait(timeout=60)
    assert log_t(out) > 0.06           # rows past the 0.06 s checkpoint were on disk
    r = isph("resume", out, "--threads", "1", "--quiet")
    assert r.returncode == 0, r.stderr
    assert_same_run(reference, out)


@pytest.mark.slow
def test_sigterm_exit_code_and_finished_run_extended(tmp_path):
    out = str(tmp_path / "run")
    proc = start("run", "hydrostatic", "--out", out, "--set", "dx=0.05", "--set", "t_end=5",
                 "--threads", "1", "--quiet")
    wait_until(out, 0.05, proc)
    proc.terminate()
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + signal.SIGTERM, err
    # where the stop came (the tank's step is 5 ms at dx 0.05: the run may be well past
    # 0.05 s when the signal is handled; it stopped at 0.325 s once)
    t_stop = log_t(out)
    assert 0.05 <= t_stop < 5.0
    t1, t2 = round(t_stop + 0.3, 3), round(t_stop + 0.4, 3)
    r = isph("resume", out, "--quiet", "--t-end", str(t1))
    assert r.returncode == 0, r.stderr
    # a finished run is not resumed again without a later --t-end
    r = isph("resume", out, "--quiet")
    assert r.returncode == 2 and "t_end" in r.stderr
    r = isph("resume", out, "--quiet", "--t-end", str(t2))
    assert r.returncode == 0, r.stderr
    t = np.array([float(row[1]) for row in rows(os.path.join(out, "log.csv"))[1:]])
    assert np.all(np.diff(t) > 0) and t[-1] == pytest.approx(t2, abs=0.01)


def test_resume_refuses_folder_without_checkpoint(tmp_path):
    r = isph("resume", str(tmp_path))
    assert r.returncode == 2 and "no run" in r.stderr


@pytest.mark.slow
def test_recorded_run_resumed_keeps_one_frame_per_time(tmp_path):
    """Frames taken after the checkpoint are dropped on resume, so none is repeated."""
    out = str(tmp_path / "run")
    rec = ["--record", "--fps", "50"]
    proc = start("run", "dambreak", "--out", out, *SETS, *rec, "--set", "checkpoint_interval=0.03")
    wait_until(out, 0.075, proc)
    proc.kill()
    proc.wait(timeout=60)
    r = isph("resume", out, "--threads", "1", "--quiet", *rec)
    assert r.returncode == 0, r.stderr
    index = rows(os.path.join(out, "frames", "frames.csv"))
    t = np.array([float(row[2]) for row in index[1:]])
    assert np.all(np.diff(t) > 0)                          # no frame twice
    assert len(t) >= 5 + 1                                 # t = 0, 0.02, ..., 0.1
    pngs = [f for f in os.listdir(os.path.join(out, "frames")) if f.endswith(".png")]
    assert len(pngs) == len(t)
