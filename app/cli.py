"""`isph`: run scenes headless, list them, benchmark, rebuild reports."""
from __future__ import annotations

import argparse
import os
import sys

from app.settings import load_config, parse_sets
from scenes import get_scene, scene_names
from scenes.base import SettingError


def _scene_source(arg):
    """What config.yaml records so that `isph resume` finds the scene again."""
    return os.path.abspath(arg) if arg.endswith(".py") else arg


def _print_done(out, summary):
    print(f"wrote {out}: {summary['steps']} steps, {summary['wall_time_s']:.1f} s wall, "
          f"{summary['particle_steps_per_s']:.3g} particle-steps/s, "
          f"mean CG iterations {summary['mean_cg_iterations']:.1f}")
    m = summary.get("metrics") or {}
    for k, v in m.items():
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            print(f"  {k}: {v:.4g}")
    return 0


OUTPUT_ERROR_EXIT = 5     # writing the output failed (a full disk); the last checkpoint intact


def _guarded(out, fn):
    """Run fn() -> summary; a blow-up, an interruption or a failed write becomes a message
    and an exit code."""
    from app.runner import Interrupted, OutputError
    from app.simulation import BlowUp
    try:
        summary = fn()
    except OutputError as e:
        print(f"isph: the run stopped: {e}", file=sys.stderr)
        return OUTPUT_ERROR_EXIT
    except BlowUp as e:
        print(f"isph: the run stopped: {e}\nisph: the last good state is in "
              f"{os.path.join(out, 'last_good.npz')}", file=sys.stderr)
        return 3
    except Interrupted as e:
        print(f"isph: interrupted: {e}\nisph: continue it with `isph resume {out}`",
              file=sys.stderr)
        return 128 + (e.signum or 2)
    return _print_done(out, summary)


def cmd_run(a):
    from app.recording import recording_attachments
    from app.runner import run_scene
    scene = get_scene(a.scene)
    s = scene.resolve(load_config(a.config), parse_sets(a.set))
    out = a.out or os.path.join("runs", scene.name)
    attach = recording_attachments(a)
    return _guarded(out, lambda: run_scene(scene, s, out, force=a.force, arch=a.arch,
                                           threads=a.threads, quiet=a.quiet,
                                           scene_source=_scene_source(a.scene), attach=attach,
                                           allow_large=a.allow_large))


def cmd_resume(a):
    from app.runner import resume_run
    from app.recording import recording_attachments
    attach = recording_attachments(a)
    return _guarded(a.run_dir, lambda: resume_run(a.run_dir, t_end=a.t_end, arch=a.arch,
                                                  threads=a.threads, quiet=a.quiet,
                                                  attach=attach))


def cmd_scenes(a):
    from scenes.base import SHARED_SETTINGS
    for name in scene_names():
        sc = get_scene(name)
        d = sc.defaults()
        print(f"{name}: {sc.description}")
        if a.verbose:
            for k, spec in sc.spec().items():
                shared = " (shared)" if k in SHARED_SETTINGS and k not in sc.settings else ""
                unit = f" {spec.unit}" if getattr(spec, "unit", "") else ""
                print(f"    {k} = {d.get(k)!r}  [{spec.describe()}{unit}] {spec.help}{shared}")
        else:
            own = ", ".join(f"{k}={d.get(k)!r}" for k in sc.settings)
            print(f"    settings: {own}")
            print(f"    shared: dx={d['dx']!r}, t_end={d['t_end']!r}, ... (isph scenes -v for all)")
    return 0


def cmd_bench(a):
    from app.bench import run_bench
    return run_bench(steps=a.steps, arch=a.arch, threads=a.threads, sizes=a.dx,
                     cg_tol=a.cg_tol, preconditioners=a.preconditioner, scene=a.scene,
                     operators=a.operator)


def cmd_report(a):
    from app.report import rebuild_report
    return rebuild_report(a.run_dir)


def build_parser():
    from app.gui import add_gui_parser
    from app.recording import add_record_options
    p = argparse.ArgumentParser(prog="isph", description="2D ISPH dam-break simulations on Taichi",
                                epilog="--debug (anywhere): show the traceback behind a refused "
                                "setting or a scene file that cannot be loaded")
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="run a scene headless into an output folder")
    r.add_argument("scene", help="scene name (isph scenes) or a path to a scene .py file")
    r.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a setting (YAML value)")
    r.add_argument("--config", metavar="FILE.yaml", help="settings file")
    r.add_argument("--out", metavar="DIR", help="output folder (default runs/SCENE)")
    r.add_argument("--force", action="store_true", help="overwrite an output folder that holds a run")
    r.add_argument("--arch", default="cpu", choices=["cpu", "cuda", "gpu", "vulkan"])
    r.add_argument("--threads", type=int, default=None, help="CPU threads (default: all)")
    r.add_argument("--quiet", action="store_true", help="no progress line")
    r.add_argument("--allow-large", action="store_true",
                   help="run even where the particle count's memory estimate exceeds 80 %% of "
                   "this machine's available memory")
    add_record_options(r)
    r.set_defaults(fn=cmd_run)
    rs = sub.add_parser("resume", help="continue an interrupted run from its checkpoint",
                        description="Continue a run from RUN_DIR/checkpoint.npz (written every "
                        "checkpoint_wall_s seconds of wall clock, every checkpoint_interval "
                        "simulated seconds if set, at the end, and on Ctrl-C/SIGTERM). The "
                        "streams are cut back to the checkpoint and appended to.")
    rs.add_argument("run_dir")
    rs.add_argument("--t-end", type=float, default=None,
                    help="a new end time (to run a finished run further)")
    rs.add_argument("--arch", default="cpu", choices=["cpu", "cuda", "gpu", "vulkan"])
    rs.add_argument("--threads", type=int, default=None)
    rs.add_argument("--quiet", action="store_true")
    add_record_options(rs)
    rs.set_defaults(fn=cmd_resume)
    sc = sub.add_parser("scenes", help="list scenes and their settings")
    sc.add_argument("-v", "--verbose", action="store_true", help="every setting with its range")
    sc.set_defaults(fn=cmd_scenes)
    b = sub.add_parser("bench", help="per-phase timings of the ISPH step")
    b.add_argument("--steps", type=int, default=40)
    b.add_argument("--dx", type=float, action="append", help="spacings (default 0.014, 0.007, 0.0035: about 6k, 24k, 96k fluid particles)")
    b.add_argument("--cg-tol", type=float, default=1e-6)
    b.add_argument("--preconditioner", action="append", choices=["jacobi", "multigrid", "none"],
                   help="CG preconditioners to compare, side by side in one process "
                   "(default: jacobi and multigrid)")
    b.add_argument("--operator", action="append", choices=["stored", "matrix_free"],
                   help="PPE products to compare (default: stored)")
    b.add_argument("--scene", default=None,
                   help="bench this scene at its own settings (default: a dam break of the "
                   "paper's shape, 4.65 m x 0.25 m)")
    b.add_argument("--arch", default="cpu", choices=["cpu", "cuda", "gpu", "vulkan"])
    b.add_argument("--threads", type=int, default=None)
    b.set_defaults(fn=cmd_bench)
    rp = sub.add_parser("report", help="rebuild a run's report from its folder")
    rp.add_argument("run_dir")
    rp.set_defaults(fn=cmd_report)
    add_gui_parser(sub)
    from app.sweep import add_sweep_parser; add_sweep_parser(sub)  # noqa: E702
    from app.validate import add_validate_parser; add_validate_parser(sub)  # noqa: E702
    return p


def main(argv=None):
    argv = list(sys.argv[1:] if argv is None else argv)
    # --debug anywhere on the line: a refused setting or scene file shows its traceback too
    debug = "--debug" in argv
    argv = [x for x in argv if x != "--debug"]
    a = build_parser().parse_args(argv)
    try:
        return a.fn(a)
    except SettingError as e:
        if debug:
            import traceback
            err = e.__cause__ or e
            traceback.print_exception(type(err), err, err.__traceback__)
        print(f"isph: error: {e}", file=sys.stderr)
        return 2
    except FileExistsError as e:
        print(f"isph: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
