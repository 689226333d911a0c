"""The blocked prefix sum (kernels/scan.py) of the neighbour grid's cells and the PPE's compact
rows: it must equal the serial scan exactly (integers), at every length (one block, a partial
last block, exact multiples, a single count), with zeros and large counts."""
import numpy as np
import pytest


@pytest.mark.parametrize("n", [1, 31, 32, 33, 1000, 1024, 1025, 8034, 25126])
def test_exclusive_scan_equals_the_serial_scan(ti_debug, n):
    import taichi as ti
    from kernels.scan import ExclusiveScan, scan_block
    counts, out = ti.field(ti.i32, shape=n), ti.field(ti.i32, shape=n + 1)
    scan = ExclusiveScan(n)
    assert scan.block == scan_block(n) and scan.block % 32 == 0
    assert scan.n_blocks * scan.block >= n > (scan.n_blocks - 1) * scan.block

    @ti.kernel
    def run():
        scan.scan(counts, out)

    rng = np.random.default_rng(n)
    c = rng.integers(0, 60, n).astype(np.int32)
    c[rng.random(n) < 0.3] = 0              # Dirichlet rows and empty cells count nothing
    counts.from_numpy(c)
    out.from_numpy(np.full(n + 1, -7, np.int32))     # every entry must be written
    run()
    ref = np.concatenate([[0], np.cumsum(c)]).astype(np.int64)
    np.testing.assert_array_equal(out.to_numpy(), ref)
    run()                                   # again: nothing carried over from the last call
    np.testing.assert_array_equal(out.to_numpy(), ref)


def test_scan_block_is_about_sqrt_n():
    from kernels.scan import scan_block
    assert scan_block(1) == 32 and scan_block(1024) == 32 and scan_block(1025) == 64
    assert 1000 <= scan_block(10 ** 6) < 1032
