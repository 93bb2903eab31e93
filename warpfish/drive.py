"""``OpenLoopDrive``: the paper's experiment, a fixed alternating muscle drive per fish."""

from __future__ import annotations

import numpy as np
import warp as wp

from warpfish.kernels.drive import open_loop_drive

from .model import Control, Model

__all__ = ["OpenLoopDrive"]


class OpenLoopDrive:
    """Sets ``control.muscle_rest_length`` from time.

    ``waveform`` "square" (the paper's: lengthen a-b and shorten c-d, then the reverse) or
    "sine"; ``frequency`` (Hz), ``amplitude`` (alpha, fraction of the natural length) and
    ``phase_lag`` (rad between successive pairs; > 0 travels head to tail) are scalars or
    arrays [fish_count] (one value per fish).
    """

    def __init__(self, model: Model, waveform: str, frequency, amplitude, phase_lag):
        if waveform not in ("square", "sine"):
            raise ValueError(f"waveform must be 'square' or 'sine', got {waveform!r}")
        self.model = model
        self.waveform = 0 if waveform == "square" else 1
        n = model.fish_count

        def per_fish(x, name):
            a = np.broadcast_to(np.asarray(x, dtype=np.float32), (n,)).copy()
            if not np.all(np.isfinite(a)):
                raise ValueError(f"drive {name} must be finite")
            return wp.array(a, dtype=float, device=model.device)

        self.frequency = per_fish(frequency, "frequency")
        self.amplitude = per_fish(amplitude, "amplitude")
        self.phase_lag = per_fish(phase_lag, "phase_lag")

    def apply(self, control: Control, time: float) -> None:
        """Write the rest lengths for time ``time`` (s) into ``control``."""
        m = self.model
        if m.muscle_count == 0:
            return
        wp.launch(
            open_loop_drive,
            dim=(m.fish_count, m.muscle_count),
            inputs=[
                float(time),
                self.waveform,
                self.frequency,
                self.amplitude,
                self.phase_lag,
                m.muscle_pair,
                m.muscle_sign,
                m.muscle_natural_length,
            ],
            outputs=[control.muscle_rest_length],
            device=m.device,
        )
