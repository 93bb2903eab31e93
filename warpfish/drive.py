"""``OpenLoopDrive``: the paper's experiment, a fixed alternating muscle drive per fish, as the
:class:`warpfish.kernels.drive.Drive` struct the substep kernels take."""

from __future__ import annotations

import functools

import numpy as np
import warp as wp

from warpfish.kernels.drive import Drive, advance_clock
from warpfish.kernels.enums import Waveform

from .model import Model

__all__ = ["OpenLoopDrive"]


class OpenLoopDrive:
    """The drive's parameters and clock; ``JointLoopSolver.simulate(..., drive=...)`` evaluates it
    inside the substep kernel at every substep's time and leaves the last rest lengths in the
    control.

    ``waveform`` "square" (the paper's: lengthen a-b and shorten c-d, then the reverse) or
    "sine"; ``frequency`` (Hz), ``amplitude`` (alpha, fraction of the natural length) and
    ``phase_lag`` (rad between successive pairs; > 0 travels head to tail) are scalars or
    arrays [fish_count] (one value per fish, ``fish_count`` the batch the drive drives). ``dt``
    (s) is the substep: the clock counts substeps on the device.

    ``kernel_drive`` is the :class:`~warpfish.kernels.drive.Drive` struct of these arrays (built
    once; :meth:`disabled` is the struct of no drive).
    """

    WAVEFORMS = (Waveform.SQUARE.label, Waveform.SINE.label)
    """The waveforms a drive may have, by scene name."""

    def __init__(self, model: Model, waveform: str, frequency, amplitude, phase_lag, dt: float, *, fish_count: int = 1):
        if waveform not in self.WAVEFORMS:
            raise ValueError(f"waveform must be 'square' or 'sine', got {waveform!r}")
        self.model = model
        self.waveform = Waveform.parse(waveform)
        n = int(fish_count)

        def per_fish(x, name):
            a = np.broadcast_to(np.asarray(x, dtype=np.float32), (n,)).copy()
            if not np.all(np.isfinite(a)):
                raise ValueError(f"drive {name} must be finite")
            return wp.array(a, dtype=float, device=model.device)

        self.frequency = per_fish(frequency, "frequency")
        self.amplitude = per_fish(amplitude, "amplitude")
        self.phase_lag = per_fish(phase_lag, "phase_lag")
        # the rules of the scene's [drive] keys, for values given per fish
        amp, freq = self.amplitude.numpy(), np.abs(self.frequency.numpy())
        if not ((amp >= 0.0) & (amp < 1.0)).all():
            raise ValueError(f"drive amplitude must be in [0, 1) (rest lengths > 0), got {amp.min():g}..{amp.max():g}")
        if not (freq < 0.5 / dt).all():
            raise ValueError(f"drive frequency {freq.max():g} Hz is not below the substeps' Nyquist {0.5 / dt:g} Hz")

        self.dt = float(dt)
        self.step = wp.zeros(1, dtype=int, device=model.device)
        d = Drive()
        d.waveform = int(self.waveform)
        d.step, d.frequency, d.amplitude, d.phase_lag = self.step, self.frequency, self.amplitude, self.phase_lag
        self.kernel_drive = d

    @staticmethod
    @functools.cache
    def disabled() -> Drive:
        """The :class:`~warpfish.kernels.drive.Drive` of no drive (waveform ``Waveform.NONE``,
        no arrays; any device): the kernels take the rest lengths from the control."""
        d = Drive()
        d.waveform = int(Waveform.NONE)
        return d

    @property
    def fish_count(self) -> int:
        """The fish the drive drives (its per-fish arrays' length)."""
        return self.frequency.shape[0]

    @property
    def time(self) -> float:
        """The drive's clock (s): substeps taken times ``dt``; a host read (synchronises)."""
        return float(self.step.numpy()[0]) * self.dt

    def advance(self, substeps: int = 1) -> None:
        """Move the clock on by ``substeps`` substeps, on the device."""
        wp.launch(advance_clock, dim=1, inputs=[self.step, int(substeps)], device=self.model.device)
