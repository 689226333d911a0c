"""Scenes: plain numpy geometry and settings.  `get_scene(name or path)` returns a Scene."""
import importlib.util
import inspect
import os

from scenes.base import Scene, SettingError


def _builtin():
    from scenes.dambreak import DamBreak
    from scenes.hydrostatic import Hydrostatic
    found = {c.name: c for c in (Hydrostatic, DamBreak)}
    for mod, cls in (("scenes.ozmen2014", "Ozmen2014"), ("scenes.sill", "Sill")):
        try:
            m = importlib.import_module(mod)
        except ModuleNotFoundError:
            continue
        found[getattr(m, cls).name] = getattr(m, cls)
    return found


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
        spec.loader.exec_module(mod)
        classes = [c for _, c in inspect.getmembers(mod, inspect.isclass)
                   if issubclass(c, Scene) and c is not Scene and c.__module__ == mod.__name__]
        if len(classes) != 1:
            raise SettingError(f"{name_or_path} must define exactly one Scene subclass, "
                               f"found {len(classes)}")
        return classes[0]()
    raise SettingError(f"unknown scene '{name_or_path}' (known: {', '.join(sorted(scenes))}, "
                       f"or a path to a .py file defining a Scene)")
