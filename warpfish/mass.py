"""The plates' mass properties, numpy only: a box plate's mass and inertia, and the water's
added mass by strip theory.

Used by the builder (the model the kernels integrate), by the scene's spring check
(:mod:`warpfish.stability`, which must not build a fish) and by the fish a trajectory file
describes (:class:`warpfish.trajectory.FishDescription`): all three take the added mass from
:func:`water_added_mass` (the description stores it) and the mass plus added mass from
:func:`body_mass` and :func:`body_inertia`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["body_inertia", "body_mass", "box_mass_properties", "water_added_mass"]


def box_mass_properties(size: Sequence[float], density: float) -> tuple[float, np.ndarray]:
    """(mass kg, inertia [3, 3] kg m^2 about the centre, box frame) of a uniform box of ``size``
    (m, along x, y, z) and ``density`` (kg/m^3)."""
    x, y, z = (float(s) for s in size)
    mass = density * x * y * z
    return mass, np.diag([mass / 12.0 * (y * y + z * z), mass / 12.0 * (x * x + z * z), mass / 12.0 * (x * x + y * y)])


def water_added_mass(size: Sequence[Sequence[float]], water) -> tuple[np.ndarray, np.ndarray]:
    """Added mass [P] (kg) for motion along the plate normal (y) and added moments of inertia
    [P, 3] (kg m^2, plate frame: about x, y, z) of plates of ``size`` [P] (length, thickness,
    height; m) in ``water`` (a scene's ``[water]``, :class:`~warpfish.scene.WaterSection`), by
    strip theory.

    A flat plate of height ``h`` (half-height ``a``) moving normal to itself carries the fluid
    of a cylinder of radius ``a`` per unit length, ``rho pi a^2`` (Lamb, Sec. 71; Lighthill's
    elongated-body theory uses the same section value); over the plate's length ``L`` and times
    the scene's coefficient ``C_a``:

        m_a = C_a rho pi a^2 L,     I_a,z = m_a L^2 / 12 (yaw: the normal velocity varies
        along the length),          I_a,x = C_a rho pi a^4 L / 8 (roll about the length
        axis: a plate rotating about its centre line, Lamb).

    Tangential motion (x, z) and rotation about the normal (y) carry none (thin plate).
    Zero when the water or ``added_mass`` is off.
    """
    P = len(size)
    if not (water.enabled and water.added_mass):
        return np.zeros(P), np.zeros((P, 3))
    c = water.added_mass_coefficient * water.density * np.pi
    length = np.array([s[0] for s in size], dtype=np.float64)
    a = 0.5 * np.array([s[2] for s in size], dtype=np.float64)
    m_a = c * a**2 * length
    added_inertia = np.stack([c * a**4 * length / 8.0, np.zeros(P), m_a * length**2 / 12.0], axis=1)
    return m_a, added_inertia


def body_mass(mass: np.ndarray, added_mass: np.ndarray) -> np.ndarray:
    """[P, 3] (kg) each plate's ``mass`` [P] plus the water's ``added_mass`` [P] along the plate
    axes x, y (normal), z: what the kernels divide the forces by. In the dtype numpy gives the
    sum (the builder passes its float32 masses, as the kernels hold them)."""
    m = np.asarray(mass)
    return np.stack([m, m + np.asarray(added_mass), m], axis=1)


def body_inertia(inertia: np.ndarray, added_inertia: np.ndarray) -> np.ndarray:
    """[P, 3, 3] (kg m^2, plate frame) each plate's ``inertia`` [P, 3, 3] plus the water's
    ``added_inertia`` [P, 3] (about the plate axes)."""
    return np.asarray(inertia) + np.asarray(added_inertia)[:, :, None] * np.eye(3)
