"""The documentation: the front page's size and results table, the settings reference made
from the table, the site's build, and every command the README and the tutorial show."""
import json
import os
import re
import shlex
import shutil
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SUMMARY = "docs/validation/quick.json"
PAGES_WITH_RESULTS = ["README.md", "docs/index.md", "docs/validation/index.md"]


def read(path):
    with open(os.path.join(ROOT, path)) as f:
        return f.read()


def test_readme_is_a_front_page():
    text = read("README.md")
    assert len(text) <= 12000, len(text)
    blocks = re.findall(r"```bash\n(.*?)```", text, re.S)
    assert blocks[0].strip().endswith("isph run ozmen2014 --out runs/ozmen2014")
    assert blocks[1].strip().endswith("python -m pytest -q")
    # .ci/run calls the README's test command
    assert "pip install -e '.[test]' && python -m pytest -q" in read(".ci/run")


def test_settings_reference_is_made_from_the_table():
    from app.settings_reference import reference_markdown
    from kernels.settings import SHARED_SETTINGS
    text = read("docs/settings.md")
    assert text == reference_markdown(), \
        "docs/settings.md is stale: python -m app.settings_reference docs/settings.md"
    for k in SHARED_SETTINGS:
        assert f"| `{k}` |" in text


@pytest.mark.parametrize("page", PAGES_WITH_RESULTS)
def test_results_tables_are_the_validation_summary(page):
    from app.results_table import block_of, results_table
    r = json.loads(read(SUMMARY))
    assert block_of(read(page)) == results_table(r, SUMMARY), \
        f"{page}: python -m app.results_table {SUMMARY} {' '.join(PAGES_WITH_RESULTS)}"
    assert r["all_finished"]


def test_results_table_quotes_each_measure():
    from app.results_table import results_table
    r = {"quality": "quick", "repeat": 2, "git_revision": "abc", "started": "now",
         "cases": {"tank": {"runs": [{"status": "finished"}, {"status": "failed"}],
                            "measures": {"e": {"label": "error", "unit": "%", "mean": 1.234,
                                               "sd": 0.5, "paper": 9.24}}}}}
    t = results_table(r, "x.json")
    assert "| tank | error | % | 1.23 +- 0.50 | 9.24 | 1/2 |" in t


def test_docs_site_builds_without_warnings(tmp_path):
    if shutil.which("mkdocs") is None and not os.path.exists(
            os.path.join(os.path.dirname(sys.executable), "mkdocs")):
        pytest.skip("mkdocs not installed (pip install -e '.[docs]')")
    exe = shutil.which("mkdocs") or os.path.join(os.path.dirname(sys.executable), "mkdocs")
    # (Material's banner about MkDocs 2 says WARNING on every build; it is not the site's,
    # and .ci/run silences it the same way)
    env = dict(os.environ, NO_MKDOCS_2_WARNING="1")
    r = subprocess.run([exe, "build", "--strict", "--site-dir", str(tmp_path / "site")],
                       cwd=ROOT, capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "WARNING" not in r.stderr
    assert (tmp_path / "site" / "settings" / "index.html").exists()


# ---------------------------------------------------------------- the commands shown
def shown_commands():
    """Every `isph ...` command of the README's, the getting-started page's and the
    tutorial's bash blocks (after the install part of a `... && isph ...` line) and inline
    code, each once."""
    out, seen = [], set()
    for page in ("README.md", "docs/getting-started.md", "docs/tutorial.md"):
        text = read(page)
        found = []
        for block in re.findall(r"```bash\n(.*?)```", text, re.S):
            for line in block.strip().splitlines():
                found.append(line.split("#")[0].strip().split("&&")[-1].strip())
        prose = re.sub(r"```.*?```", "", text, flags=re.S)
        prose = re.sub(r"<!-- results:start -->.*?<!-- results:end -->", "", prose, flags=re.S)
        found += [c.strip() for c in re.findall(r"`(isph [^`]+)`", prose)]
        for part in found:
            # a command, not a usage line (isph run SCENE ...) or a fragment
            key = part.replace("examples/column_against_wall.py", "column.py")
            if part.startswith("isph ") and key not in seen and not re.search(
                    r"[A-Z]{3,}|\[|\.\.\.", part) and len(part.split()) >= 2:
                seen.add(key)
                out.append((page, part))
    return out


def _run(cmd, tmp_path, timeout):
    args = shlex.split(cmd)
    args = [a.replace("column.py", os.path.join(ROOT, "examples", "column_against_wall.py"))
            for a in args]
    if "--out" in args:
        i = args.index("--out")
        args[i + 1] = str(tmp_path / os.path.basename(args[i + 1]))
    elif args[1] in ("run", "sweep", "validate"):
        args += ["--out", str(tmp_path / "out")]
    env = dict(os.environ)
    return subprocess.run([sys.executable, "-m", "app.cli"] + args[1:], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=timeout)


def test_the_shown_commands_are_known():
    cmds = shown_commands()
    assert len(cmds) >= 6
    sub = {c.split()[1] for _, c in cmds}
    assert {"run", "gui", "validate", "sweep"} <= sub


@pytest.mark.slow
@pytest.mark.parametrize("page,cmd", shown_commands())
def test_each_shown_command_runs(page, cmd, tmp_path):
    # exactly as shown (the output folder under tmp_path)
    if cmd.split()[1] == "gui":
        pytest.skip("a window driven by keys: tests/test_gui.py runs it under Xvfb")
    r = _run(cmd, tmp_path, 3000)
    assert r.returncode == 0, (cmd, r.stderr[-3000:])
