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

import numba

#: Decorator of compiled kernels: no Python objects (``nopython``), cached on disk, IEEE
#: semantics kept (no ``fastmath``: results must equal the reference paths to rounding), and the
#: GIL released so a node's executor threads are not blocked while a kernel runs.
kernel = functools.partial(numba.njit, cache=True, nogil=True, fastmath=False, error_model="numpy")
