"""`isph report RUN_DIR`: recompute a run's metrics and rebuild its report from its folder."""
from __future__ import annotations

import json
import os
import sys

from app.output import write_json
from app.report_context import ReportContext
from app.runner import INCOMPLETE, RunData
from scenes import get_scene


def rebuild_report(run_dir: str) -> int:
    if not os.path.isfile(os.path.join(run_dir, "config.yaml")):
        print(f"isph report: {run_dir} is not a run folder (no config.yaml)", file=sys.stderr)
        return 2
    if os.path.exists(os.path.join(run_dir, INCOMPLETE)):
        print(f"isph report: {run_dir} holds an unfinished or failed run", file=sys.stderr)
        return 2
    run = RunData(run_dir)
    scene = get_scene(run.config["scene"])
    s = scene.resolve(run.config["settings"])
    metrics = scene.metrics(s, run)
    path = os.path.join(run_dir, "summary.json")
    summary = json.load(open(path)) if os.path.exists(path) else {}
    summary["metrics"] = metrics
    write_json(path, summary)
    files = scene.report(s, run, ReportContext(run_dir))
    print(f"rebuilt {run_dir}: " + ", ".join(["summary.json"] + list(files)))
    return 0
