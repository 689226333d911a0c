"""Taichi start-up: one ti.init per process, with the arch and precision of the run, and a
cheaper source-position message for Taichi's compiler front end."""
import taichi as ti

_current = None


def _source_position(ctx, node) -> str:
    """Where an AST node of a kernel is, for Taichi's messages: file, line, function, the
    source line and a caret line under the node (one line; Taichi 1.7's own also wraps
    both at 80 columns)."""
    msg = f'File "{ctx.file}", line {node.lineno + ctx.lineno_offset}, in {ctx.func.func.__name__}:\n'
    src = ctx.src[node.lineno - 1]
    if node.lineno == node.end_lineno:
        col, end = ctx.indent + node.col_offset, ctx.indent + node.end_col_offset
        return msg + src + "\n" + " " * col + "^" * max(1, end - col) + "\n"
    return msg + src + "\n"


def use_fast_source_positions() -> bool:
    """Taichi 1.7's front end formats a position message for every AST node it turns into IR
    (its src_info_guard, kept for an error's report), by textwrap, before a kernel is looked
    up in the offline cache: 56,000 messages on the hump's first step, whose kernels then took
    4.3-5.5 s to materialise (kernels cached), 1.9-2.6 s with this one.  The message is only
    read when compilation fails; this one names the same file, line, function and source
    line without the wrapping.  Applied on Taichi 1.7 only (the private hook it replaces is
    1.7's); returns whether it was applied."""
    from taichi.lang.ast import ast_transformer_utils as utils
    ctx_cls = getattr(utils, "ASTTransformerContext", None)
    if tuple(ti.__version__[:2]) != (1, 7) or ctx_cls is None or \
            not hasattr(ctx_cls, "get_pos_info"):
        return False
    ctx_cls.get_pos_info = _source_position
    return True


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
    use_fast_source_positions()
    ti.init(**kw)
    _current = key
    return arch


def parallel_threads() -> int:
    """Threads a parallel loop of the running Taichi is split over (1 off the CPU)."""
    cfg = ti.lang.impl.current_cfg()
    if cfg.arch != ti.x64 and cfg.arch != ti.arm64:
        return 1
    return max(1, int(cfg.cpu_max_num_threads))
