"""The paper's alternating muscle drive: ``Drive``, its parameters as one struct;
``drive_rest_length``, evaluated inside the fused substep kernel (:mod:`.substep`);
``advance_clock``, a step counter kept in a device array.

Pair ``k`` is driven by ``u_k(t) = s(2 pi f t - k phi)`` with ``s = sin``
(:attr:`.enums.Waveform.SINE`) or the square wave ``sign(sin)`` (:attr:`.enums.Waveform.SQUARE`);
``phi`` > 0 delays the tail pairs (a wave travelling head to tail). The rest lengths are
``L0 (1 + alpha u)`` for the a-b spring of a pair and ``L0 (1 - alpha u)`` for c-d
(``muscle_sign`` = +1 / -1).
"""

import warp as wp

from .enums import Waveform

wp.set_module_options({"enable_backward": False})


@wp.struct
class Drive:
    """The open-loop drive of every fish (built by :class:`warpfish.OpenLoopDrive`). A drive
    whose ``waveform`` is :attr:`.enums.Waveform.NONE` (a default-constructed ``Drive``, its
    arrays unset) is off: the kernels then take the rest lengths from the control."""

    waveform: int  # Waveform, the same for every fish
    step: wp.array(dtype=int)  # [1] the drive's clock: substeps taken (time = step * the solver's dt)
    frequency: wp.array(dtype=float)  # [fish] Hz
    amplitude: wp.array(dtype=float)  # [fish] alpha, fraction of the natural length
    phase_lag: wp.array(dtype=float)  # [fish] rad between successive pairs


@wp.kernel
def advance_clock(step: wp.array(dtype=int), count: int):
    """step[0] += count (one thread; time stays on the device so that the loop can be
    graph-captured, and is an integer count of steps so that it does not drift). The clock of
    the drive (substeps) and of the brain (control periods)."""
    step[0] = step[0] + count


@wp.func
def drive_rest_length(
    drive: Drive,
    fish: int,
    time: float,
    pair: int,
    sign: float,
    natural_length: float,
) -> float:
    """Rest length (m) at ``time`` (s) of fish ``fish``'s muscle of pair ``pair`` and side
    ``sign`` (``drive`` must be on)."""
    u = wp.sin(2.0 * wp.pi * drive.frequency[fish] * time - drive.phase_lag[fish] * float(pair))
    if drive.waveform == Waveform.SQUARE:
        u = wp.where(u >= 0.0, 1.0, -1.0)
    return natural_length * (1.0 + drive.amplitude[fish] * sign * u)
