"""kernels/runtime.py: Taichi's start-up, and the cheaper source positions of its front end."""
import pytest


def test_fast_source_positions_are_in_use(ti_debug):
    # Invariant: after init_taichi the front end formats positions with ours (Taichi 1.7)
    import taichi as ti
    from taichi.lang.ast import ast_transformer_utils as utils

    from kernels import runtime
    assert tuple(ti.__version__[:2]) == (1, 7)
    assert runtime.use_fast_source_positions()
    assert utils.ASTTransformerContext.get_pos_info is runtime._source_position


def test_a_compile_error_still_names_the_file_line_and_source(ti_debug):
    # Invariant: a kernel that fails to compile reports where, as Taichi's own message does:
    # this file, the line of the faulty statement, the function and the statement's text
    import taichi as ti
    from taichi.lang.exception import TaichiCompilationError
    f = ti.field(ti.f64, shape=4)

    @ti.kernel
    def broken():
        for i in range(4):
            f[i] = undefined_name_here * 2.0  # noqa: F821

    with pytest.raises(TaichiCompilationError) as err:
        broken()
    msg = str(err.value)
    assert "undefined_name_here" in msg
    assert __file__.split("/")[-1] in msg and "in broken" in msg
    # the line number printed is the faulty statement's
    src = open(__file__).read().splitlines()
    want = next(k + 1 for k, s in enumerate(src) if "f[i] = undefined_name_here" in s)
    assert f"line {want}" in msg
