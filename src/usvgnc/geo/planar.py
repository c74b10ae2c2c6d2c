"""Planar vectors in the per-step kernels."""

import math

from usvgnc._jit import kernel

__all__ = ["planar_norm"]


@kernel
def planar_norm(x, y):
    """Euclidean norm ``sqrt(x^2 + y^2)`` of a planar vector (in the vector's units).

    The closed loop takes three per step (ground speed for guidance and for the record,
    the distance travelled for the metrics). libm's ``hypot`` guards the squares against
    overflow and underflow and costs about 14 ns a call here, sqrt about 1; for
    components between 1e-150 and 1e150 in magnitude (speeds, step lengths, positions)
    the squares neither overflow nor underflow and the result is within one unit in the
    last place of ``hypot``.
    """
    return math.sqrt(x * x + y * y)
