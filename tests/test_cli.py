"""The command line: settings parsing and bad input (one clear error, non-zero exit, no output)."""
import os
import subprocess
import sys

import pytest

from app.cli import main
from app.settings import parse_sets
from scenes import get_scene, scene_names
from scenes.base import SettingError


def run_cli(args, cwd):
    return subprocess.run([sys.executable, "-m", "app.cli"] + args, cwd=cwd,
                          capture_output=True, text=True, timeout=300,
                          env={**os.environ, "PYTHONPATH": os.getcwd()})


def test_set_values_are_yaml():
    assert parse_sets(["gauges=[0.3,0.9]", "dt=null", "dx=0.01"]) == \
        {"gauges": [0.3, 0.9], "dt": None, "dx": 0.01}
    # YAML 1.1 reads 1e-6 as a string: the setting still takes it as a number
    s = get_scene("dambreak").resolve(parse_sets(["cg_tol=1e-6", "gauges=[1e-1]"]))
    assert s["cg_tol"] == 1e-6 and s["gauges"] == [0.1]


@pytest.mark.parametrize("override, fragment", [
    ({"dxx": 0.01}, "unknown setting 'dxx'"),
    ({"dx": -0.01}, "'dx'"),
    ({"dx": 0.0}, "'dx'"),
    ({"dx": "fine"}, "'dx' must be a number"),
    ({"cg_max_iter": 1.5}, "'cg_max_iter' must be an integer"),
    ({"gauges": [0.1, 5.0]}, "'gauges'"),
    ({"column_height": 1.0}, "'column_height'"),
    ({"beta": 1.5}, "'beta'"),
    ({"precision": "f16"}, "'precision'"),
])
def test_bad_settings_name_the_setting(override, fragment):
    with pytest.raises(SettingError) as e:
        get_scene("dambreak").resolve(override)
    assert fragment in str(e.value)


def test_bad_input_exits_nonzero_without_output(tmp_path):
    out = tmp_path / "run"
    cfg = tmp_path / "bad.yaml"
    cfg.write_text("dx: 0.01\ncolum_width: 0.1\n")          # a typo
    r = run_cli(["run", "dambreak", "--config", str(cfg), "--out", str(out)], cwd=tmp_path)
    assert r.returncode == 2
    assert "unknown setting 'colum_width'" in r.stderr
    assert not out.exists()
    r = run_cli(["run", "dambreak", "--set", "dx=-1", "--out", str(out)], cwd=tmp_path)
    assert r.returncode == 2 and "'dx'" in r.stderr and not out.exists()
    r = run_cli(["run", "nosuchscene", "--out", str(out)], cwd=tmp_path)
    assert r.returncode == 2 and "unknown scene" in r.stderr


def test_scenes_lists_every_scene(capsys):
    assert main(["scenes"]) == 0
    text = capsys.readouterr().out
    for name in scene_names():
        assert name + ":" in text
    assert {"hydrostatic", "dambreak"} <= set(scene_names())


def test_existing_run_not_overwritten(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "summary.json").write_text("{}")
    r = run_cli(["run", "hydrostatic", "--out", str(out), "--set", "t_end=0.01"], cwd=tmp_path)
    assert r.returncode == 2 and "--force" in r.stderr
    assert (out / "summary.json").read_text() == "{}"


@pytest.mark.parametrize("scene, yaml_text, setting, allowed", [
    ("ozmen2014", "hump_lenght: 1.0\n", "hump_lenght", "known:"),               # unknown key
    ("ozmen2014", "dx: fine\n", "'dx'", "allowed: float (0.0, 1.0]"),             # wrong type
    ("ozmen2014", "dx: -0.014\n", "'dx'", "allowed: float (0.0, 1.0]"),           # negative
    ("ozmen2014", "dx: 0\n", "'dx'", "allowed: float (0.0, 1.0]"),                # zero
    ("ozmen2014", "hump_height: 0.35\n", "'hump_height'", "allowed: [0, 0.3)"),   # over the wall
    ("sill", "gauges: [19.5, 40.0]\n", "'gauges'", "allowed: (0, flume_length = 38.0)"),
    ("dambreak", "gauges: [0.5]\n", "'gauges'", "allowed: (0, 0.4572)"),
    ("ozmen2014", "reservoir_length: 9.0\n", "'reservoir_length'", "allowed: (0, 8.9)"),
    ("sill", "gate_x: 40.0\n", "'gate_x'", "allowed: (0, flume_length = 38.0)"),
])
def test_bad_yaml_names_setting_and_range(tmp_path, capsys, scene, yaml_text, setting, allowed):
    """One clear error naming the setting and its allowed range, exit 2, no output folder."""
    cfg = tmp_path / "settings.yaml"
    cfg.write_text(yaml_text)
    out = tmp_path / "run"
    assert main(["run", scene, "--config", str(cfg), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("isph: error:") == 1
    assert setting in err and allowed in err, err
    assert not out.exists()
