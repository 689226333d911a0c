"""The README's scripting example runs: a custom hump scene, stepped by hand, run headless
with a callback of its own, one gauge plotted; and `isph run` takes the same file."""
import os
import subprocess
import sys

import pytest

import numpy as np

from app.output import read_csv

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EXAMPLE = os.path.join(ROOT, "examples", "custom_hump.py")


@pytest.mark.slow
def test_example_script_runs_and_plots_a_gauge(tmp_path):
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, EXAMPLE, "--dx", "0.02", "--t-end", "0.4", "--out",
                        str(out)], capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "by hand: 20 steps" in r.stdout
    assert (out / "gauge.png").stat().st_size > 5000
    g = read_csv(str(out / "gauges.csv"))
    # the surge (front speed ~ 2 sqrt(g h0) = 2.8 m/s) has passed x = 1.2 m by t = 0.4 s,
    # and has not yet crossed the hump to x = 2.4 m
    assert g["x=1.2"][-1] > 0.02
    assert np.all(g["x=2.4"] < 1e-9)
    assert not (out / "INCOMPLETE").exists()


@pytest.mark.slow
def test_isph_runs_the_example_file(tmp_path):
    out = tmp_path / "run2"
    r = subprocess.run([sys.executable, "-m", "app.cli", "run", EXAMPLE, "--set", "dx=0.02",
                        "--set", "t_end=0.05", "--out", str(out), "--quiet"],
                       capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert (out / "summary.json").exists() and (out / "gauges.csv").exists()
