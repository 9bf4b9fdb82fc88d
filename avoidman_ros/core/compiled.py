"""Compiled kernels: one place that decides how hot loops are compiled.

The GA evaluates a population of 3 × 64 configurations every control period; in numpy each
stage is a few array operations per link and primitive, and at this size numpy's per-call
overhead (~1 µs a call, hundreds of calls) dominates the arithmetic. Kernels decorated with
:data:`kernel` are compiled by numba to machine code once and cached on disk next to their
module (``__pycache__``), so later processes (every node of a run) load them in milliseconds.

Every kernel is checked in the tests against an independent reference: the numpy or pinocchio
path, coal, or a closed form.
"""

from __future__ import annotations

import functools
import hashlib
import os
from types import ModuleType

import numba
import numpy as np

#: Decorator of compiled kernels: no Python objects (``nopython``), cached on disk, IEEE
#: semantics kept (no ``fastmath``: results must equal the reference paths to rounding), and the
#: GIL released so a node's executor threads are not blocked while a kernel runs.
kernel = functools.partial(numba.njit, cache=True, nogil=True, fastmath=False, error_model="numpy")


def kernel_calling(*modules: ModuleType):
    """:data:`kernel` for a kernel that calls kernels of other ``modules``.

    A compiled caller embeds its callees, but numba's disk cache is keyed on the caller's own
    source file only: after a callee's module changes, the cached caller would keep the old
    callee (wrong results, or a crash if its signature changed). This decorator records a digest
    of the callees' source files next to the cache and drops the caller's cached machine code
    when it differs, so the caller is recompiled once.

    Args:
        modules: The modules whose kernels the decorated kernel calls.
    """

    def decorate(function):
        dispatcher = kernel(function)
        digest = hashlib.sha256()
        for module in modules:
            with open(module.__file__, "rb") as source:
                digest.update(source.read())
        try:
            marker = os.path.join(dispatcher._cache.cache_path, f"{function.__module__}.{function.__qualname__}.deps")
            with open(marker, encoding="ascii") as stream:
                recorded = stream.read()
        except (AttributeError, OSError):
            recorded = None
        if recorded != digest.hexdigest():
            try:
                dispatcher._cache.flush()
                with open(marker, "w", encoding="ascii") as stream:
                    stream.write(digest.hexdigest())
            except (AttributeError, OSError):
                pass  # no cache (e.g. read-only tree): numba compiles in memory anyway
        return dispatcher

    return decorate


@kernel
def _pairwise_block(values, start, count):
    """numpy's ``pairwise_sum`` of at most 128 numbers (no further halving)."""
    if count < 8:
        total = 0.0
        for i in range(count):
            total += values[start + i]
        return total
    r0, r1, r2, r3 = values[start], values[start + 1], values[start + 2], values[start + 3]
    r4, r5, r6, r7 = values[start + 4], values[start + 5], values[start + 6], values[start + 7]
    i = 8
    while i < count - count % 8:
        r0 += values[start + i]
        r1 += values[start + i + 1]
        r2 += values[start + i + 2]
        r3 += values[start + i + 3]
        r4 += values[start + i + 4]
        r5 += values[start + i + 5]
        r6 += values[start + i + 6]
        r7 += values[start + i + 7]
        i += 8
    total = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < count:
        total += values[start + i]
        i += 1
    return total


@kernel
def pairwise_sum(values, start, count):
    """``values[start:start + count].sum()`` exactly as numpy adds a contiguous run (same bits).

    numpy's add reduction (``pairwise_sum`` in its loops) sums fewer than 8 numbers in order,
    up to 128 with eight interleaved partial sums combined as ((r0+r1)+(r2+r3))+((r4+r5)+(r6+r7))
    then the remainder in order, and longer runs as the sum of two halves (a multiple of 8 on
    the left). A compiled kernel that replaces ``np.sum`` must reproduce this order, not just
    the value to rounding: the golden digests compare bits. ``np.sum(x, axis=(-2, -1))`` of a
    C-contiguous (B, L, K) array is ``0.0 + pairwise_sum(x[b].ravel(), 0, L*K)`` (tests: bitwise).

    The halving runs on an explicit stack: numba's on-disk cache of a self-recursive function
    crashes when it is loaded by a later process.

    Args:
        values: 1-D float array.
        start: First index.
        count: Number of elements (≥ 0).

    Returns:
        The sum, 0.0 when ``count`` is 0.
    """
    if count <= 128:
        return _pairwise_block(values, start, count)
    # Frames of the halving tree: run (start, count), whether the left half is done, its sum.
    starts = np.empty(64, dtype=np.int64)
    counts = np.empty(64, dtype=np.int64)
    left_done = np.zeros(64, dtype=np.bool_)
    left_sums = np.empty(64)
    starts[0], counts[0], left_done[0] = start, count, False
    top = 1
    while True:
        frame = top - 1
        run_start, run_count = starts[frame], counts[frame]
        half = run_count // 2
        half -= half % 8
        if not left_done[frame]:
            child_start, child_count = run_start, half
        else:
            child_start, child_count = run_start + half, run_count - half
        if child_count > 128:  # descend
            starts[top], counts[top], left_done[top] = child_start, child_count, False
            top += 1
            continue
        value = _pairwise_block(values, child_start, child_count)
        # Hand the value up until a frame still needs its right half.
        while True:
            if not left_done[frame]:
                left_sums[frame] = value
                left_done[frame] = True
                break
            value = left_sums[frame] + value
            top -= 1
            if top == 0:
                return value
            frame = top - 1
