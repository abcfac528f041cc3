"""numpy's vectorised kernels held at one instruction set where the simulator runs long.

numpy picks, when it is imported, the widest kernels the CPU has for each of its functions.
Its AVX-512 kernels of some functions (sin, cos, exp and others) round a few results in
the last bit otherwise than its AVX2 ones, and a collection chain of 6,000 simulated moves
turns such a bit into another cable within tens of moves.  Measured on the book's full
collection: on a CPU with AVX-512 the dataset came out a second draw (another data key);
the same collection on the same CPU with numpy's AVX-512 targets disabled gave the book's
dataset bit for bit.  So the simulated chains run in processes started with those targets
disabled (`pinned_children`), and in the calling process only where numpy there uses none
of them (`move_to_a_worker`).  The choice can only be made before numpy is imported,
which is why it is made for new processes.  CPUs without AVX2, and other architectures,
are not covered: a collection there may still be a second draw.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import warnings
from collections.abc import Iterator

#: numpy's own variable: the dispatch targets a process must not use, read at import.
ENV = "NPY_DISABLE_CPU_FEATURES"

#: numpy's dispatch targets above x86-64-v3 (AVX2, FMA).  A name the CPU or the numpy build
#: does not know is ignored by numpy (with an ImportWarning, hidden by default).
WIDE_TARGETS = ("X86_V4", "AVX512_ICL", "AVX512_SPR")


def wide_kernels_active() -> bool:
    """Whether numpy in this process dispatches to any of `WIDE_TARGETS` (False where numpy
    does not say: an older or newer build without the table)."""
    try:
        from numpy._core import _multiarray_umath as umath
        features = umath.__cpu_features__
    except (ImportError, AttributeError):
        return False
    return any(features.get(t, False) for t in WIDE_TARGETS)


def move_to_a_worker() -> bool:
    """Whether simulation in this process should run in a process of `pinned_children`
    instead: numpy here uses one of `WIDE_TARGETS`.  A daemonic process (a Dask worker, say)
    may start none; there it runs here, with a warning that its results may differ from
    those made elsewhere."""
    if not wide_kernels_active():
        return False
    if mp.current_process().daemon:
        warnings.warn(f"numpy in this daemonic process uses AVX-512 kernels and it may start "
                      f"no process without them, so what it simulates may differ from a run "
                      f"elsewhere: start it with {ENV}={' '.join(WIDE_TARGETS)!r} "
                      "(cablerepro.simd)", stacklevel=2)
        return False
    return True


@contextlib.contextmanager
def pinned_children() -> Iterator[None]:
    """Processes started inside this block (spawned, so that they import numpy afresh) use
    none of `WIDE_TARGETS`; targets the environment disables already stay disabled.  The
    environment is restored afterwards, also after an error."""
    before = os.environ.get(ENV)
    have = (before or "").replace(",", " ").split()
    os.environ[ENV] = " ".join([*have, *(t for t in WIDE_TARGETS if t not in have)])
    try:
        yield
    finally:
        if before is None:
            os.environ.pop(ENV, None)
        else:
            os.environ[ENV] = before
