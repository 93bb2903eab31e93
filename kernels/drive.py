"""``drive_rest_length``: the paper's alternating muscle drive, evaluated inside the fused
substep kernel (:mod:`.substep`); ``advance_clock``: the simulation time, kept in a device array.

Pair ``k`` is driven by ``u_k(t) = s(2 pi f t - k phi)`` with ``s = sin`` or the square wave
``sign(sin)``; ``phi`` > 0 delays the tail pairs (a wave travelling head to tail). The rest
lengths are ``L0 (1 + alpha u)`` for the a-b spring of a pair and ``L0 (1 - alpha u)`` for c-d
(``muscle_sign`` = +1 / -1).
"""

import warp as wp

wp.set_module_options({"enable_backward": False})

WAVE_SQUARE = wp.constant(0)  # any other ``waveform`` is the sine


@wp.kernel
def advance_clock(step: wp.array(dtype=int), count: int):
    """step[0] += count (one thread; time stays on the device so that the loop can be
    graph-captured, and is an integer count of substeps so that it does not drift)."""
    step[0] = step[0] + count


@wp.func
def drive_rest_length(
    time: float,
    waveform: int,
    frequency: float,
    amplitude: float,
    phase_lag: float,
    pair: int,
    sign: float,
    natural_length: float,
) -> float:
    """Rest length (m) at ``time`` (s) of a muscle of pair ``pair`` and side ``sign``."""
    u = wp.sin(2.0 * wp.pi * frequency * time - phase_lag * float(pair))
    if waveform == WAVE_SQUARE:
        u = wp.where(u >= 0.0, 1.0, -1.0)
    return natural_length * (1.0 + amplitude * sign * u)
