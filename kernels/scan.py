"""The prefix sums of the step's counting sorts (the neighbour grid's cells, the PPE's compact
rows), as a blocked scan that runs in parallel on every backend.

A single serial loop over n counts is cheap on one CPU core (0.013 ms for the hump's 8,000
rows) but on a GPU it is one thread walking the whole array.  The blocked form (reduce each
block, scan the block sums, scan each block from its start; a serial loop inside a block) has
B + n/B + B additions on its longest path: B = sqrt(n) rounded up to a multiple of 32 makes
that about 3 sqrt(n) (3,000 for a million rows), and the result is the serial loop's exactly
(integers).
"""

import math

import taichi as ti


def scan_block(n: int) -> int:
    """The scan's block length for n counts: sqrt(n) rounded up to a multiple of 32, at least 32."""
    return max(32, 32 * math.ceil(math.sqrt(max(n, 1)) / 32))


@ti.data_oriented
class ExclusiveScan:
    """out[0] = 0, out[k + 1] = out[k] + counts[k] for k < n (i32), on fields of fixed length:
    `counts` n long, `out` n + 1 long.  `scan(counts, out)` is a Taichi function: called from a
    kernel it adds three loops to it (the blocks' sums, their serial scan, the blocks' scans)."""

    def __init__(self, n: int):
        self.n = n
        self.block = scan_block(n)
        self.n_blocks = (n + self.block - 1) // self.block
        self.block_start = ti.field(ti.i32, shape=self.n_blocks + 1)

    @ti.func
    def scan(self, counts: ti.template(), out: ti.template()):
        n, B = ti.static(self.n, self.block)
        for b in range(self.n_blocks):                 # each block's sum
            s = 0
            for k in range(b * B, ti.min((b + 1) * B, n)):
                s += counts[k]
            self.block_start[b + 1] = s
        ti.loop_config(serialize=True)
        for b in range(self.n_blocks):                 # the blocks' starts (n / B of them)
            self.block_start[b + 1] += self.block_start[b]
        for b in range(self.n_blocks):                 # within each block, from its start
            s = self.block_start[b]
            if b == 0:
                out[0] = 0
            for k in range(b * B, ti.min((b + 1) * B, n)):
                s += counts[k]
                out[k + 1] = s
