"""The enumerations that host code and kernels share, defined once.

Each is a Python ``enum.IntEnum``: on the host its members are ints (``JointType.HINGE == 1``,
so they compare with and fill numpy / Warp ``int`` arrays); inside a kernel or ``wp.func``
Warp 1.19 compiles a member (``Waveform.SQUARE``) to its integer constant, so the kernels
spell the same names (``if m.joint_type[j] == JointType.HINGE``). A struct field or kernel
argument that holds one is declared ``int``.

The scene spells them by lower-case name (``[drive] waveform = "sine"``, ``[brain] activation
= "relu"``): :meth:`SharedEnum.parse` turns that name into the member, :attr:`SharedEnum.label`
back.

This module has no kernel, so importing it compiles nothing.
"""

from __future__ import annotations

import enum
from typing import Self

__all__ = ["Activation", "JointType", "Proprioception", "SensorInput", "SharedEnum", "TankWalls", "Waveform"]


class SharedEnum(enum.IntEnum):
    """Base of the shared enums: a member's scene name is its own name in lower case."""

    @classmethod
    def parse(cls, name: str) -> Self:
        """The member named ``name`` (lower case, as the scene spells it), or ``ValueError``."""
        member = cls.__members__.get(str(name).upper())
        if member is None or str(name) != member.label:
            raise ValueError(f"{cls.__name__} must be one of {cls.labels()}, got {name!r}")
        return member

    @classmethod
    def labels(cls) -> tuple[str, ...]:
        """Every member's name in lower case, in value order."""
        return tuple(m.label for m in sorted(cls))

    @property
    def label(self) -> str:
        return self.name.lower()


class JointType(SharedEnum):
    """``Model.joint_type``: a fixed joint (no relative motion: the nose and tail tip) or a hinge
    (one rotational degree of freedom about the plate-height axis)."""

    FIXED = 0
    HINGE = 1


class Waveform(SharedEnum):
    """``[drive] waveform`` of the open-loop drive: ``sin`` or the square wave ``sign(sin)``;
    ``NONE`` (0, a zero-initialised drive struct's value): no drive, the muscle rest lengths
    come from the control."""

    NONE = 0
    SQUARE = 1
    SINE = 2


class Activation(SharedEnum):
    """``[brain] activation`` of the hidden layers (the output layer is always ``tanh``)."""

    TANH = 0
    RELU = 1


class Proprioception(SharedEnum):
    """``[brain] proprioception``: which own-body inputs the network gets after the four
    photosensor inputs: none, the hinge angles, or the muscle strains."""

    NONE = 0
    HINGES = 1
    MUSCLES = 2


class SensorInput(SharedEnum):
    """``[sensor] inputs``: what the photosensor gives the network, each one input, in the order
    listed. ``intensity``; the light's direction as two angles, ``bearing`` / pi (+ to the
    left, in (-1, 1]) and ``elevation`` / (pi/2); or as the three components of its unit
    vector in the head frame, ``forward`` (cos elevation cos bearing), ``left`` (cos
    elevation sin bearing) and ``up`` (sin elevation), which are continuous all round (the
    bearing jumps from +1 to -1 behind the fish); ``distance`` / ``[sensor] distance_scale``.
    Outside the field of view every input is 0."""

    INTENSITY = 0
    BEARING = 1
    ELEVATION = 2
    DISTANCE = 3
    FORWARD = 4
    LEFT = 5
    UP = 6


class TankWalls(SharedEnum):
    """``[tank] walls``: no walls (an open sea), the inner faces of a box, or a vertical
    cylinder with its floor and ceiling."""

    NONE = 0
    BOX = 1
    CYLINDER = 2
