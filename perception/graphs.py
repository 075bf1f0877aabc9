"""Batch sizes for CUDA-graph reuse.

The likelihood and the ICP capture their launches in a CUDA graph per batch size. The filter asks
for many sizes (every multi-start has its own count of candidates), and a capture costs far more
than a replay, so a batch is padded up to the next of a few sizes (by repeating its last row, whose
result is dropped): four graphs per octave of sizes, at most a quarter more work above `SMALLEST`
rows (a smaller batch launches SMALLEST).
"""

from __future__ import annotations

SMALLEST = 16


def padded_size(n: int, cap: int | None = None) -> int:
    """The batch size to launch for `n` rows: `SMALLEST` or more, rounded up to a multiple of a
    quarter of the power of two at or below n (16, 20, 24, 28, 32, 40, ..., 64, 80, ...), and no
    more than `cap` (if given, at least n)."""
    n = int(n)
    if n <= SMALLEST:
        size = SMALLEST
    else:
        step = (1 << (n.bit_length() - 1)) // 4
        size = -(-n // step) * step
    return size if cap is None else min(size, int(cap))
