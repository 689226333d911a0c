"""The results table of the front page and the validation pages, made from an
`isph validate` summary (validation.json), never typed in:

    python -m app.results_table docs/validation/quick.json README.md docs/validation/index.md

rewrites the block between `<!-- results:start -->` and `<!-- results:end -->` in each file.
tests/test_docs.py checks that the committed blocks are what this makes of the committed
summary."""
from __future__ import annotations

import json
import sys

START, END = "<!-- results:start -->", "<!-- results:end -->"


def _num(v, unit):
    if v is None:
        return "-"
    if unit == "rho0 g H":
        return f"{v:.4f}"
    if unit == "m/s" or unit == "m":
        return f"{v:.3f}"
    return f"{v:.2f}"


def results_table(r: dict, source: str) -> str:
    """Markdown: one row per case and measure, mean +- sd over the runs, the paper's value."""
    # a case run again after a change to it carries its own revision and start
    again = "".join(f"; `{n}` again at revision {c['git_revision']}, {c['started']}"
                    for n, c in r["cases"].items() if "git_revision" in c)
    L = [f"`isph validate --quality {r['quality']}` ({r['repeat']} runs a case, at git "
         f"revision {r['git_revision']}, {r['started']}{again}; summary: `{source}`):", "",
         "| case | measure | unit | mean +- sd | the paper's | runs |", "|---|---|---|---|---|---|"]
    for name, c in r["cases"].items():
        done = sum(1 for x in c["runs"] if x["status"] == "finished")
        for key, m in c["measures"].items():
            unit = m["unit"].replace(" (eq. 22)", "")
            mean = _num(m["mean"], unit)
            sd = _num(m["sd"], unit)
            L.append(f"| {name} | {m['label']} | {m['unit']} | {mean} +- {sd} | "
                     f"{_num(m['paper'], unit)} | {done}/{len(c['runs'])} |")
    return "\n".join(L)


def replace_block(text: str, block: str) -> str:
    i, j = text.find(START), text.find(END)
    if i < 0 or j < i:
        raise ValueError(f"no {START} ... {END} block")
    return text[:i + len(START)] + "\n" + block + "\n" + text[j:]


def block_of(text: str) -> str:
    i, j = text.find(START), text.find(END)
    if i < 0 or j < i:
        raise ValueError(f"no {START} ... {END} block")
    return text[i + len(START):j].strip("\n")


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) < 2:
        print("usage: python -m app.results_table VALIDATION.json FILE.md [FILE.md ...]",
              file=sys.stderr)
        return 2
    with open(argv[0]) as f:
        r = json.load(f)
    block = results_table(r, argv[0])
    for path in argv[1:]:
        with open(path) as f:
            text = f.read()
        with open(path, "w") as f:
            f.write(replace_block(text, block))
    return 0


if __name__ == "__main__":
    sys.exit(main())
