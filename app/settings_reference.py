"""The settings reference page, made from the settings' own definitions (kernels/settings.py
and each scene's `settings`):

    python -m app.settings_reference docs/settings.md

tests/test_docs.py checks that the committed page is what this writes."""
from __future__ import annotations

import sys

GROUP_TITLES = [("resolution", "Resolution and scheme"), ("time step", "Time step (eq. 20)"),
                ("pressure solve", "Pressure solve"), ("physics", "Physics"),
                ("run", "Run and outputs"), ("performance", "Performance (the same physics)")]


def _value(v):
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return v
    return repr(v)


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _row(name, spec, default):
    unit = spec.unit or ""
    return (f"| `{name}` | {_cell(spec.describe())} | `{_cell(_value(default))}` | "
            f"{_cell(unit)} | {_cell(spec.help)} |")


def reference_markdown() -> str:
    from kernels.settings import SCHEMES, SHARED_SETTINGS
    from scenes import get_scene, scene_names
    L = ["# Settings reference", "",
         "Made by `python -m app.settings_reference docs/settings.md` from the settings' own "
         "definitions (`kernels/settings.py` for the shared ones, each scene's `settings` for "
         "its own); do not edit by hand.", "",
         "Every setting can be given in a YAML file (`--config FILE.yaml`) or on the command "
         "line (`--set key=value`, the value read as YAML). A value of the wrong type or out "
         "of range is refused with a message that names the setting and its allowed range "
         "(exit code 2, nothing written).", "",
         f"{len(SHARED_SETTINGS)} settings are shared by every scene. A scene's own defaults "
         "may set its resolution (`dx`), its physics and its outputs, never the scheme's "
         "numerics: every scene runs the same scheme.", ""]
    L += ["## Schemes", "",
          "`scheme` picks a named bundle of numerical choices that are not settings, with the "
          "step settings it was measured at (their defaults under it; a `--set` of one of them "
          "still wins).", "",
          "| scheme | what it is | numerical choices | step defaults |", "|---|---|---|---|"]
    for name, sch in SCHEMES.items():
        params = ", ".join(f"{k}={_value(v)}" for k, v in sch["params"].items())
        steps = ", ".join(f"{k}={_value(v)}" for k, v in sch["steps"].items()) or \
            "the defaults below"
        L.append(f"| `{name}` | {_cell(sch['doc'])} | {_cell(params)} | {_cell(steps)} |")
    L.append("")
    for group, title in GROUP_TITLES:
        rows = [(k, v) for k, v in SHARED_SETTINGS.items() if v.group == group]
        if not rows:
            continue
        L += [f"## {title}", "", "| setting | type and range | default | unit | meaning |",
              "|---|---|---|---|---|"]
        L += [_row(k, v, v.default) for k, v in rows]
        L.append("")
    L += ["## Each scene's own settings", "",
          "A scene's defaults come from the YAML file beside its module; `isph scenes -v` "
          "prints the same with the shared ones.", ""]
    for name in scene_names():
        sc = get_scene(name)
        d = sc.scene_defaults()
        L += [f"### `{name}`", "", sc.description, "",
              "| setting | type and range | default | unit | meaning |", "|---|---|---|---|---|"]
        L += [_row(k, spec, d.get(k)) for k, spec in sc.settings.items()]
        shared = {k: v for k, v in d.items() if k not in sc.settings}
        if shared:
            L += ["", "Shared settings it sets: " +
                  ", ".join(f"`{k}` = `{_cell(_value(v))}`" for k, v in shared.items()) + "."]
        L.append("")
    return "\n".join(L)


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    text = reference_markdown()
    if argv:
        with open(argv[0], "w") as f:
            f.write(text)
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
