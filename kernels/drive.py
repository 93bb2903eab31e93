"""``open_loop_drive``: the paper's alternating muscle drive (threads ``fish_id, muscle_id``).

Pair ``k`` is driven by ``u_k(t) = s(2 pi f t - k phi)`` with ``s = sin`` or the square wave
``sign(sin)``; ``phi`` > 0 delays the tail pairs (a wave travelling head to tail). The rest
lengths are ``L0 (1 + alpha u)`` for the a-b spring of a pair and ``L0 (1 - alpha u)`` for c-d
(``muscle_sign`` = +1 / -1).
"""

import warp as wp

wp.set_module_options({"enable_backward": False})

WAVE_SQUARE = wp.constant(0)
WAVE_SINE = wp.constant(1)


@wp.kernel
def open_loop_drive(
    time: float,
    waveform: int,
    fish_frequency: wp.array(dtype=float),
    fish_amplitude: wp.array(dtype=float),
    fish_phase_lag: wp.array(dtype=float),
    muscle_pair: wp.array(dtype=int),
    muscle_sign: wp.array(dtype=float),
    muscle_natural_length: wp.array(dtype=float),
    muscle_rest_length: wp.array2d(dtype=float),
):
    fish_id, muscle_id = wp.tid()
    phase = 2.0 * wp.pi * fish_frequency[fish_id] * time - fish_phase_lag[fish_id] * float(muscle_pair[muscle_id])
    u = wp.sin(phase)
    if waveform == WAVE_SQUARE:
        u = wp.where(u >= 0.0, 1.0, -1.0)
    alpha = fish_amplitude[fish_id] * muscle_sign[muscle_id]
    muscle_rest_length[fish_id, muscle_id] = muscle_natural_length[muscle_id] * (1.0 + alpha * u)
