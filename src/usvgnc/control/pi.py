"""A saturated PI step with conditional-integration anti-windup."""

from usvgnc._jit import kernel

__all__ = ["pi_step"]


@kernel
def pi_step(kp, ki, feedforward, error, integral, dt, out_min, out_max):
    """``out = sat(ff + kp e + ki \\int e)`` with clamping anti-windup.

    The integrator is frozen while the output is saturated and the error would drive it
    further into saturation, so the loop recovers at once when the error changes sign.

    Returns ``(out, integral)``.
    """
    raw = feedforward + kp * error + ki * integral
    out = min(max(raw, out_min), out_max)
    winding = (raw > out_max and error > 0.0) or (raw < out_min and error < 0.0)
    if not winding:
        integral = integral + error * dt
    return out, integral
