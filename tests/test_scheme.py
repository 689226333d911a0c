"""One scheme for every scene: the settings table is the one source of defaults, a scene's
defaults set no numerics, a named scheme is one bundle that runs on every scene, and a scene
written by a user fails clearly where it is wrong."""
import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from kernels.settings import SCHEMES, SHARED_DEFAULTS, SHARED_SETTINGS, SOLVER_SETTING_KEYS, \
    solver_arguments
from scenes import get_scene, scene_names
from scenes.base import SCENE_SETTABLE, Scene, SceneError, SettingError, check_particle_set

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EXAMPLES = os.path.join(ROOT, "examples")


def test_every_shared_setting_has_default_unit_group_and_help():
    for k, spec in SHARED_SETTINGS.items():
        assert spec.has_default, k
        assert spec.help and spec.group, k
        if spec.default is not None:
            spec.check(k, spec.default)          # the default is inside its own bounds
    assert len(SHARED_SETTINGS) <= 40


def test_solver_params_defaults_come_from_the_table():
    # SolverParams() is the default scheme with the table's defaults: no second list
    from kernels.solver import SolverParams
    p = SolverParams()
    for k in SOLVER_SETTING_KEYS:
        assert getattr(p, k) == SHARED_SETTINGS[k].default, k
    for k, v in SCHEMES["isph"]["params"].items():
        assert getattr(p, k) == v, k
    assert SolverParams(**solver_arguments(dict(SHARED_DEFAULTS))) == p


def test_no_source_file_holds_a_second_list_of_defaults():
    # the old copies (ENGINE_DEFAULTS, SOLVER_KEYS) are gone from every package
    for pkg in ("app", "kernels", "scenes"):
        for f in os.listdir(os.path.join(ROOT, pkg)):
            if f.endswith(".py"):
                text = open(os.path.join(ROOT, pkg, f)).read()
                assert "ENGINE_DEFAULTS" not in text and "SOLVER_KEYS" not in text, f


@pytest.mark.parametrize("name", scene_names())
def test_builtin_scenes_set_no_numerics_and_run_a_named_scheme(name):
    sc = get_scene(name)
    own = sc.scene_defaults()
    numerics = [k for k in own if k in SHARED_SETTINGS and k not in SCENE_SETTABLE]
    assert numerics == []
    s = sc.resolve({})
    assert s["scheme"] == "isph"           # every built-in scene runs the default scheme
    steps = SCHEMES[s["scheme"]]["steps"]
    for k in SOLVER_SETTING_KEYS:
        if k not in SCENE_SETTABLE:
            assert s[k] == steps.get(k, SHARED_DEFAULTS[k]), (name, k)


@pytest.mark.parametrize("name", scene_names() + [
    os.path.join(EXAMPLES, f) for f in ("column_against_wall.py", "wet_bed_dambreak.py")])
def test_every_scene_runs_exactly_the_engines_parameters(name):
    # Law: no built-in scene sets a solver parameter of its own, numerics or physics (the
    # walls' shear is the law of the wall for every scene); the example scenes, written as
    # a user would, get the same parameters
    from kernels.solver import SolverParams
    s = get_scene(name).resolve({})
    assert SolverParams(**solver_arguments(s)) == SolverParams()
    assert s["wall_shear"] == "log_law" and s["wall_roughness"] == 0.0


def test_a_scene_that_sets_numerics_in_its_defaults_is_refused():
    class Tuned(Scene):
        name = "tuned"
        default_settings = {"courant": 0.2, "dx": 0.05}
    with pytest.raises(SettingError, match=r"scene 'tuned' sets the scheme's numerics.*courant"):
        Tuned().resolve({})
    # the same setting on the command line is the user's choice
    class Plain(Scene):
        name = "plain"
    assert Plain().resolve({"courant": 0.2})["courant"] == 0.2


def test_a_named_scheme_brings_its_step_and_an_override_still_wins():
    sc = get_scene("dambreak")
    s = sc.resolve({"scheme": "paper"})
    for k, v in SCHEMES["paper"]["steps"].items():
        assert s[k] == v
    assert solver_arguments(s)["density_error_correction"] == "velocity"
    assert sc.resolve({"scheme": "paper", "courant": 0.2})["courant"] == 0.2
    with pytest.raises(SettingError, match="scheme"):
        sc.resolve({"scheme": "tuned"})


@pytest.mark.parametrize("name,scheme", [
    pytest.param(n, k, marks=pytest.mark.slow)      # the smoke test steps the default one
    for n in ("hydrostatic", "dambreak", "ozmen2014", "sill", "lobovsky2014")
    for k in SCHEMES])
def test_every_scheme_steps_every_scene(name, scheme):
    # 30 steps of each scene at a coarse spacing under each scheme: finite, every solve
    # converged, the water kept
    from app.runner import make_solver
    sc = get_scene(name)
    coarse = {"hydrostatic": 0.05, "dambreak": 0.0114, "ozmen2014": 0.05, "sill": 0.1,
              "lobovsky2014": 0.03}[name]
    extra = {"settle_time": 0.0} if name == "sill" else {}
    s = sc.resolve({"dx": coarse, "scheme": scheme, **extra})
    solver, ps, _ = make_solver(sc, s, threads=1)
    n0 = ps.count(0)
    for _ in range(30):
        info = solver.step()
        assert info.cg_converged and np.isfinite(info.max_speed)
    assert info.n_fluid == n0 or ps.outlet_x is not None
    assert info.max_speed < 3.0 * np.sqrt(9.81 * 1.0)


# ---------------------------------------------------------------- scenes that are wrong
def _scene_with(body):
    ns = {}
    exec("from scenes.base import Scene\nfrom scenes.geometry import assemble, fluid_block, "
         "wall_with_dummies\nimport numpy as np\n" + body, ns)
    return [v for v in ns.values() if isinstance(v, type) and issubclass(v, Scene)
            and v is not Scene][0]()


def test_create_particles_returning_none_names_the_scene():
    sc = _scene_with("class Forgot(Scene):\n    name = 'forgot'\n"
                     "    def create_particles(self, s):\n        fluid_block(0, 1, 0, 1, s['dx'])\n")
    with pytest.raises(SceneError, match=r"scene 'forgot': create_particles\(s\) returned None; "
                                         r"it must return a kernels.particles.ParticleSet"):
        sc.particles(sc.resolve({"dx": 0.1}))
    with pytest.raises(SceneError, match="returned a list"):
        check_particle_set("x", [1, 2])


def test_water_overlapping_a_wall_says_where_and_how_many():
    sc = _scene_with(
        "class Overlap(Scene):\n    name = 'overlap'\n"
        "    def create_particles(self, s):\n"
        "        dx = s['dx']\n"
        "        box = np.array([[0.0, 1.0], [0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])\n"
        "        fluid = fluid_block(-0.2, 0.5, 0.0, 0.4, dx)     # 0.2 m through the left wall\n"
        "        w = wall_with_dummies(box, dx, 2)\n"
        "        return assemble(fluid, [w], dx, (-0.5, 1.5, -0.5, 1.5))\n")
    with pytest.raises(SceneError) as e:
        sc.particles(sc.resolve({"dx": 0.05}))
    msg = str(e.value)
    # the left wall row at x = -dx/2, its dummies at -3dx/2, -5dx/2: the fluid columns at
    # x < 0 sit on or beside them (columns of 8 particles)
    m = re.search(r"(\d+) fluid particles lie within dx/2 = 0.025 m of a wall or dummy", msg)
    assert m and int(m.group(1)) >= 8 and "x -0.1" in msg and "scene 'overlap'" in msg


def test_the_cli_refuses_a_broken_scene_file_with_exit_2(tmp_path):
    f = tmp_path / "broken.py"
    f.write_text("from scenes.base import Scene\n\nclass Broken(Scene):\n    name = 'broken'\n"
                 "    def create_particles(self, s):\n        return None\n")
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "app.cli", "run", str(f), "--out", str(out)],
                       cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 2
    assert "scene 'broken': create_particles(s) returned None" in r.stderr
    assert not (out / "summary.json").exists()


# ---------------------------------------------------------------- the tutorial's scene
def test_the_tutorial_scene_is_the_example_file():
    text = open(os.path.join(ROOT, "docs", "tutorial.md")).read()
    code = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    assert code == open(os.path.join(EXAMPLES, "column_against_wall.py")).read()


def test_the_tutorial_scene_at_a_coarse_dx_has_a_clean_pressure(tmp_path):
    # the tutorial's command at a coarse spacing (dx 0.04, 0.6 s: the collapse and the
    # impact on the far wall), at the defaults: no water in tension, a smooth field
    out = tmp_path / "column_coarse"
    r = subprocess.run([sys.executable, "-m", "app.cli", "run",
                        os.path.join(EXAMPLES, "column_against_wall.py"), "--set", "dx=0.04",
                        "--set", "t_end=0.6", "--out", str(out), "--quiet", "--threads", "1"],
                       cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    summary = json.load(open(out / "summary.json"))
    pf = summary["pressure_field"]
    assert summary["status"] == "finished"
    assert pf["max_tension_share"] <= 0.01
    assert pf["mean_local_noise"] <= 0.03
    assert (out / "pressures.csv").exists()
