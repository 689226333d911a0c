"""What a careless user can do to a run, and what the app answers: a setting far beyond the
machine is refused before anything is allocated; a damaged checkpoint falls back to the one
before it; a scene file that does not import, an output path that cannot be written, a disk
that fills during a run and two runs into one folder each end in one message and an exit
code, never a traceback."""
import errno
import os
import subprocess
import sys
import time

import numpy as np
import pytest

ISPH = [sys.executable, "-m", "app.cli"]
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
QUICK = ["--set", "dx=0.05", "--set", "t_end=0.06", "--set", "output_interval=0.01",
         "--set", "checkpoint_interval=0.02", "--threads", "1", "--quiet"]


def isph(*args):
    return subprocess.run(ISPH + list(args), cwd=ROOT, capture_output=True, text=True, timeout=600)


# ------------------------------------------------------------------ size
def test_far_too_small_dx_is_refused_before_anything_is_allocated(tmp_path):
    out = tmp_path / "big"
    t0 = time.perf_counter()
    r = isph("run", "dambreak", "--set", "dx=0.00001", "--out", str(out))
    assert r.returncode == 2
    assert time.perf_counter() - t0 < 60          # not minutes of allocation
    msg = r.stderr
    assert "Traceback" not in msg
    assert "dx = 1e-05" in msg and "particles" in msg and "available" in msg
    assert "--allow-large" in msg and "MemAvailable" in msg
    assert not out.exists()                        # nothing written


def test_size_estimate_against_the_built_particle_sets():
    # Law: the estimate (coarse probe, fluid ~ 1/dx^2, boundary ~ 1/dx) is within 15 % of the
    # particles a scene really builds, at its default dx and at half of it
    from app.preflight import estimate_particles
    from scenes import get_scene, scene_names
    for name in scene_names():
        sc = get_scene(name)
        for f in (1.0, 0.5):
            s = sc.resolve({"dx": sc.defaults()["dx"] * f})
            est = estimate_particles(sc, s)
            n = sc.create_particles(s).n
            assert abs(est["n"] / n - 1.0) < 0.15, (name, f, est, n)


def test_memory_limit_comes_from_the_given_machine():
    # the default sill (25k particles, ~55 MB of fields + runtime) is refused on a machine
    # with 100 MB available, accepted with 10 GB, and --allow-large skips the check
    from app.preflight import check_size, solver_bytes
    from scenes import get_scene
    from scenes.base import SettingError
    sc = get_scene("sill")
    s = sc.resolve()
    est = check_size(sc, s, memory=10e9)
    assert 2e4 < est["n"] < 3e4 and est["bytes"] == solver_bytes(est["n"], s)
    with pytest.raises(SettingError, match=r"dx = 0.025 would build about .* particles"):
        check_size(sc, s, memory=100e6)
    assert check_size(sc, s, allow_large=True, memory=100e6)["n"] == est["n"]


# ------------------------------------------------------------------ damaged checkpoints
@pytest.fixture(scope="module")
def stopped_run(tmp_path_factory):
    """A hydrostatic run to 0.06 s with checkpoints every 0.02 s: the newest and the one
    before it are kept."""
    out = str(tmp_path_factory.mktemp("ck") / "run")
    r = isph("run", "hydrostatic", "--out", out, *QUICK)
    assert r.returncode == 0, r.stderr
    return out


def test_previous_checkpoint_is_kept(stopped_run):
    from app.runner import load_checkpoint
    new = load_checkpoint(os.path.join(stopped_run, "checkpoint.npz"))
    prev = load_checkpoint(os.path.join(stopped_run, "checkpoint.prev.npz"))
    assert float(new["solver"]["t"]) >= 0.06 - 1e-9
    assert 0.0 < float(prev["solver"]["t"]) < float(new["solver"]["t"])


def _copy_run(src, dst):
    import shutil
    shutil.copytree(src, dst)
    return str(dst)


def test_truncated_checkpoint_falls_back_to_the_one_before(stopped_run, tmp_path):
    from app.runner import load_checkpoint
    run = _copy_run(stopped_run, tmp_path / "run")
    ck = os.path.join(run, "checkpoint.npz")
    t_prev = float(load_checkpoint(os.path.join(run, "checkpoint.prev.npz"))["solver"]["t"])
    data = open(ck, "rb").read()
    with open(ck, "wb") as f:
        f.write(data[: len(data) // 2])               # truncated
    r = isph("resume", run, "--t-end", "0.08", "--threads", "1", "--quiet")
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr
    assert f"{ck} is damaged" in r.stderr and "checkpoint.prev.npz" in r.stderr
    assert f"t = {t_prev:.6g} s" in r.stderr
    t = np.loadtxt(os.path.join(run, "log.csv"), delimiter=",", skiprows=1, usecols=1)
    assert t[-1] >= 0.08 - 1e-9 and np.all(np.diff(t) > 0)   # one continuous log


def test_both_checkpoints_damaged_is_one_message(stopped_run, tmp_path):
    run = _copy_run(stopped_run, tmp_path / "run")
    for name in ("checkpoint.npz", "checkpoint.prev.npz"):
        with open(os.path.join(run, name), "wb") as f:
            f.write(b"PK\x03\x04 not a zip")
    r = isph("resume", run, "--t-end", "0.08")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "checkpoint.npz is damaged" in r.stderr and "cannot be resumed" in r.stderr
    assert "--force" in r.stderr


# ------------------------------------------------------------------ scene files
def test_scene_file_that_does_not_import(tmp_path):
    bad = tmp_path / "my_scene.py"
    bad.write_text("import numpy as np\nimport no_such_module_here\n")
    r = isph("run", str(bad), "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert str(bad) in r.stderr and "ModuleNotFoundError" in r.stderr
    assert "no_such_module_here" in r.stderr and "line 2" in r.stderr and "--debug" in r.stderr
    r = isph("run", str(bad), "--out", str(tmp_path / "o"), "--debug")
    assert r.returncode == 2 and "Traceback" in r.stderr and "my_scene.py" in r.stderr
    syn = tmp_path / "syntax.py"
    syn.write_text("x = 1\ndef f(:\n")
    r = isph("run", str(syn))
    assert r.returncode == 2 and "SyntaxError" in r.stderr and "line 2" in r.stderr
    assert not (tmp_path / "o").exists()


# ------------------------------------------------------------------ the output path
def test_out_path_blocked_by_a_file(tmp_path):
    f = tmp_path / "afile"
    f.write_text("x")
    for out in (f, f / "sub"):
        r = isph("run", "hydrostatic", "--out", str(out), *QUICK)
        assert r.returncode == 2 and "Traceback" not in r.stderr
        assert f"--out {out}" in r.stderr and f"{f} is a file" in r.stderr


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a read-only folder")
def test_out_path_read_only(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    os.chmod(ro, 0o555)
    try:
        r = isph("run", "hydrostatic", "--out", str(ro / "run"), *QUICK)
        assert r.returncode == 2 and "Traceback" not in r.stderr
        assert f"--out {ro / 'run'}" in r.stderr
    finally:
        os.chmod(ro, 0o755)


def test_disk_full_during_a_run_stops_with_the_checkpoint_intact(tmp_path, monkeypatch, capsys):
    # the disk 'fills' at the 5th snapshot (t = 0.04 s): the run stops with exit code 5 and a
    # message, the checkpoint of t = 0.02 s reads back whole, and the run resumes to its end
    import app.runner as runner
    from app.cli import main
    real = runner.write_npz
    calls = {"snap": 0}

    def full_disk(path, **arrays):
        if "snapshots" in path:
            calls["snap"] += 1
        if calls["snap"] >= 5:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), path)
        return real(path, **arrays)

    monkeypatch.setattr(runner, "write_npz", full_disk)
    out = str(tmp_path / "run")
    rc = main(["run", "hydrostatic", "--out", out, *QUICK])
    err = capsys.readouterr().err
    assert rc == 5, err
    assert "the disk is full" in err and "checkpoint.npz" in err and "isph resume" in err
    ck = runner.load_checkpoint(os.path.join(out, "checkpoint.npz"))
    assert float(ck["solver"]["t"]) == pytest.approx(0.02, abs=0.005)
    assert os.path.exists(os.path.join(out, "INCOMPLETE"))
    assert not os.path.exists(os.path.join(out, "summary.json"))   # no result passed off
    monkeypatch.setattr(runner, "write_npz", real)                 # space freed
    assert main(["resume", out, "--threads", "1", "--quiet"]) == 0
    assert not os.path.exists(os.path.join(out, "INCOMPLETE"))


# ------------------------------------------------------------------ two runs, one folder
def test_second_run_into_a_busy_folder_is_refused(tmp_path):
    out = str(tmp_path / "run")
    first = subprocess.Popen(ISPH + ["run", "hydrostatic", "--out", out, "--set", "dx=0.05",
                                     "--set", "t_end=30", "--threads", "1", "--quiet"],
                             cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        lock = os.path.join(out, ".isph.lock")
        t0 = time.time()
        while not (os.path.exists(os.path.join(out, "log.csv")) and os.path.exists(lock)):
            assert first.poll() is None, first.communicate()
            assert time.time() - t0 < 120
            time.sleep(0.2)
        before = sorted(os.listdir(out))
        for force in ([], ["--force"]):
            r = isph("run", "hydrostatic", "--out", out, *QUICK, *force)
            assert r.returncode == 2 and "Traceback" not in r.stderr
            assert f"another isph run (pid {first.pid})" in r.stderr
        r = isph("resume", out)
        assert r.returncode == 2 and f"pid {first.pid}" in r.stderr
        assert set(before) <= set(os.listdir(out))          # the first run's files untouched
        assert first.poll() is None                          # and it is still running
    finally:
        first.terminate()
        first.communicate(timeout=120)
    # once the first has ended the folder is free again (a resume may continue it)
    from app.preflight import RunLock
    RunLock(out).release()
