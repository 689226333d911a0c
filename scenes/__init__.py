"""Scenes: plain numpy geometry and settings.  `get_scene(name or path)` returns a Scene."""
import importlib.util
import inspect
import os
import traceback

from scenes.base import Scene, SettingError


def _builtin():
    from scenes.dambreak import DamBreak
    from scenes.hydrostatic import Hydrostatic
    found = {c.name: c for c in (Hydrostatic, DamBreak)}
    for mod, cls in (("scenes.ozmen2014", "Ozmen2014"), ("scenes.sill", "Sill"),
                     ("scenes.lobovsky2014", "Lobovsky2014")):
        try:
            m = importlib.import_module(mod)
        except ModuleNotFoundError:
            continue
        found[getattr(m, cls).name] = getattr(m, cls)
    return found


class SceneFileError(SettingError):
    """A scene file whose import fails: the file, the error and its line in one message."""

    def __init__(self, path, error):
        where = ""
        if isinstance(error, SyntaxError) and error.lineno:
            where = f" (line {error.lineno})"
        else:
            frames = [f for f in traceback.extract_tb(error.__traceback__)
                      if os.path.abspath(f.filename) == os.path.abspath(path)]
            if frames:
                where = f" (line {frames[-1].lineno})"
        super().__init__(f"scene file {path} cannot be loaded: {type(error).__name__}: "
                         f"{error}{where}; run with --debug for the traceback")


def scene_names():
    return sorted(_builtin())


def get_scene(name_or_path: str) -> Scene:
    """A built-in scene by name, or the Scene subclass defined in a Python file."""
    scenes = _builtin()
    if name_or_path in scenes:
        return scenes[name_or_path]()
    if name_or_path.endswith(".py") and os.path.isfile(name_or_path):
        spec = importlib.util.spec_from_file_location("user_scene", name_or_path)
        mod = importlib.util.module_from_spec(spec)
        try:
            spec.loader.exec_module(mod)
        except (Exception, SystemExit) as e:
            raise SceneFileError(name_or_path, e) from e
        classes = [c for _, c in inspect.getmembers(mod, inspect.isclass)
                   if issubclass(c, Scene) and c is not Scene and c.__module__ == mod.__name__]
        if len(classes) != 1:
            raise SettingError(f"{name_or_path} must define exactly one Scene subclass, "
                               f"found {len(classes)}")
        return classes[0]()
    raise SettingError(f"unknown scene '{name_or_path}' (known: {', '.join(sorted(scenes))}, "
                       f"or a path to a .py file defining a Scene)")
