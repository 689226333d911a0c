"""Shared fixtures of the test suite."""
import pytest


@pytest.fixture(scope="module")
def ti_debug():
    """Taichi on the CPU in f64 with debug checks (out-of-bounds field access raises).
    Module scope: init_taichi resets Taichi only when the options change, so every module
    that uses this fixture shares one Taichi runtime; a solver must not outlive its module."""
    from kernels.runtime import init_taichi
    return init_taichi(arch="cpu", precision="f64", debug=True)
