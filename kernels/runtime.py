"""Taichi start-up: one ti.init per process, with the arch and precision of the run."""
import taichi as ti

_current = None


def init_taichi(arch: str = "cpu", precision: str = "f64", debug: bool = False,
                threads: int | None = None) -> str:
    """Initialise Taichi (again, after ti.reset(), if the options changed).
    Returns the arch actually used."""
    global _current
    key = (arch, precision, debug, threads)
    if _current == key:
        return _current[0]
    if _current is not None:
        ti.reset()
        from .state import forget_pending_values
        forget_pending_values()
    archs = {"cpu": ti.cpu, "cuda": ti.cuda, "gpu": ti.gpu, "vulkan": ti.vulkan}
    if arch not in archs:
        raise ValueError(f"arch must be one of {sorted(archs)}, got {arch!r}")
    fp = {"f64": ti.f64, "f32": ti.f32}[precision]
    kw = dict(arch=archs[arch], default_fp=fp, debug=debug, log_level=ti.WARN,
              offline_cache=True)
    if threads:
        kw["cpu_max_num_threads"] = int(threads)
    ti.init(**kw)
    _current = key
    return arch


def parallel_threads() -> int:
    """Threads a parallel loop of the running Taichi is split over (1 off the CPU)."""
    cfg = ti.lang.impl.current_cfg()
    if cfg.arch != ti.x64 and cfg.arch != ti.arm64:
        return 1
    return max(1, int(cfg.cpu_max_num_threads))
