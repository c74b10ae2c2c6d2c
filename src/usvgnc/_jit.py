"""The one compilation switch of the project.

Every per-step equation (path query, guidance, speed policy, controllers, dynamics) is a
plain function on numbers decorated with :func:`kernel`. The single-vehicle simulator and
the batched simulator call the very same compiled functions, so there is one source of
truth for every equation. Set ``NUMBA_DISABLE_JIT=1`` to run them as plain Python (for
debugging or coverage).

Caveat of numba's on-disk cache: a cached kernel is invalidated when *its own* source file
changes, not when a kernel it calls (in another file) does. After editing kernels, delete
the ``*.nbi``/``*.nbc`` files under ``src/usvgnc`` (``find src -name '*.nb?' -delete``).
"""

import numba

__all__ = ["borrowing_kernel", "kernel", "standalone_kernel"]


def kernel(fn):
    """Compile ``fn`` in nopython mode with an on-disk cache (no fastmath: bit-exact IEEE).

    Kernels are inlined into their callers at numba-IR level: passing records that hold
    arrays (a path) across a call costs atomic reference-count updates, which dominate
    small functions; inlined, they cancel out.
    """
    return numba.njit(cache=True, nogil=True, inline="always")(fn)


def standalone_kernel(fn):
    """Compile ``fn`` on its own, called rather than inlined: driver loops (the batch
    calls one per thread, the GIL released) and large matrix code such as the EKF, whose
    inlining would multiply the compile time of every closed loop for no run-time gain."""
    return numba.njit(cache=True, nogil=True)(fn)


def borrowing_kernel(fn):
    """Like :func:`standalone_kernel`, compiled without numba's reference counting (NRT).

    For hot driver loops that only *borrow* arrays owned by their caller (paths, output
    buffers): every inlined call that passes a record holding arrays (a path has a dozen)
    costs atomic reference-count updates that numba's pruning pass cannot remove across
    branches. Measured on the ideal-navigation closed loop: 367 -> 133 ns per step, with
    bit-identical results. The rules, which the compiler does not check: allocate no
    array, and return no array or record that holds one (the caller would own a reference
    it was never given). Code that allocates (the EKF) stays under :func:`standalone_kernel`.
    """
    return numba.njit(cache=True, nogil=True, _nrt=False)(fn)
