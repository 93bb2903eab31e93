"""The body measured from plate poses (host side, numpy, float64): the outline, joint
separations, hinge angles, muscle lengths and the mechanical energy. The swimming figures
(speed, heading, amplitudes, frequency ...) are :mod:`warpfish.kinematics`.

Every function reads the fish from a :class:`~warpfish.trajectory.FishDescription`; ``fish``
may also be anything that carries one (a :class:`~warpfish.trajectory.Trajectory` as
``.fish``, a :class:`~warpfish.model.Model` as ``.description``). Shapes: ``pos`` [..., plates,
3] (m, world), ``quat`` [..., plates, 4] (xyzw), leading dimensions broadcast (frames, fish).
"""

from __future__ import annotations

import numpy as np

from .geometry import quat_conj, quat_mul, quat_rotate
from .trajectory import FishDescription, Trajectory

__all__ = [
    "describe",
    "hinge_angles",
    "joint_errors",
    "mechanical_energy",
    "midline",
    "muscle_lengths",
    "outline_nodes",
    "plate_ends",
]


def describe(fish) -> FishDescription:
    """The :class:`FishDescription` of ``fish``: itself, a trajectory's ``.fish`` or a model's
    ``.description``."""
    if isinstance(fish, FishDescription):
        return fish
    if isinstance(fish, Trajectory):
        return fish.fish
    d = getattr(fish, "description", None)
    if isinstance(d, FishDescription):
        return d
    raise TypeError(f"no fish description in a {type(fish).__name__}")


def _at(points: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    return np.broadcast_to(points, shape)


def plate_ends(traj: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """Front and rear ends of every plate's mid-line [F, fish, plates, 3] (m, world)."""
    half = np.zeros((traj.fish.plate_count, 3))
    half[:, 0] = 0.5 * traj.fish.plate_size[:, 0]
    shape = traj.plate_pos.shape
    front = traj.plate_pos - quat_rotate(traj.plate_quat, _at(half, shape))
    rear = traj.plate_pos + quat_rotate(traj.plate_quat, _at(half, shape))
    return front, rear


def _sides(traj: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """Each side's nodes [F, fish, n + 1, 3] (m, world), nose to tail: its plates' front ends,
    then its last plate's rear end (the tail tip)."""
    front, rear = plate_ends(traj)
    left, right = traj.fish.left, traj.fish.right
    if len(left) == 0:
        raise ValueError("this fish has no left and right sides (ModelBuilder.sides), so no outline")
    side_l = np.concatenate([front[:, :, left], rear[:, :, left[-1:]]], axis=2)
    side_r = np.concatenate([front[:, :, right], rear[:, :, right[-1:]]], axis=2)
    return side_l, side_r


def outline_nodes(traj: Trajectory) -> np.ndarray:
    """The closed outline [F, fish, 2n+1, 3] (m, world): the left side's plates' front ends
    nose to tail, its last plate's rear end (the tail tip, node ``n``), then the right side's
    plates' front ends back to the nose (``n`` = ``fish.side_count``)."""
    side_l, side_r = _sides(traj)
    return np.concatenate([side_l, side_r[:, :, ::-1][:, :, 1:]], axis=2)


def midline(traj: Trajectory) -> np.ndarray:
    """Midline nodes [F, fish, n + 1, 3] (m, world), halfway between the left and the right
    side's nodes: node 0 the nose (the front ends of the nose pair), node ``n`` the tail tip
    (the rear ends of the tail pair)."""
    side_l, side_r = _sides(traj)
    return 0.5 * (side_l + side_r)


def joint_errors(fish, pos: np.ndarray, quat: np.ndarray) -> np.ndarray:
    """Joint separation |anchor_child - anchor_parent| [..., joints] (m) for poses
    ``pos`` [..., plates, 3], ``quat`` [..., plates, 4]."""
    d = describe(fish)
    par, chi = d.joint_parent, d.joint_child
    pp = pos[..., par, :] + quat_rotate(quat[..., par, :], _at(d.joint_anchor_parent, pos[..., par, :].shape))
    pc = pos[..., chi, :] + quat_rotate(quat[..., chi, :], _at(d.joint_anchor_child, pos[..., chi, :].shape))
    return np.linalg.norm(pc - pp, axis=-1)


def hinge_angles(fish, quat: np.ndarray) -> np.ndarray:
    """Signed hinge angles [..., joints] (rad, 0 for fixed joints) for ``quat`` [..., plates, 4],
    as :func:`warpfish.kernels.hinges.hinge_angle` computes them."""
    d = describe(fish)
    qp, qc = quat[..., d.joint_parent, :], quat[..., d.joint_child, :]
    err = quat_mul(np.broadcast_to(quat_conj(d.joint_rel_rest), qp.shape), quat_mul(quat_conj(qp), qc))
    theta = 2.0 * np.arctan2((err[..., :3] * d.joint_axis_child).sum(-1), err[..., 3])
    return np.where(d.hinge, theta, 0.0)


def muscle_lengths(fish, pos: np.ndarray, quat: np.ndarray) -> np.ndarray:
    """Anchor-to-anchor length of every muscle [..., muscles] (m) for poses ``pos``
    [..., plates, 3] and ``quat`` [..., plates, 4]."""
    d = describe(fish)
    a, b = d.muscle_plate_a, d.muscle_plate_b
    ra = quat_rotate(quat[..., a, :], _at(d.muscle_anchor_a, pos[..., a, :].shape))
    rb = quat_rotate(quat[..., b, :], _at(d.muscle_anchor_b, pos[..., b, :].shape))
    return np.linalg.norm(pos[..., b, :] + rb - pos[..., a, :] - ra, axis=-1)


def mechanical_energy(
    fish, pos: np.ndarray, quat: np.ndarray, v: np.ndarray, w: np.ndarray, rest_length: np.ndarray | None = None
) -> np.ndarray:
    """Kinetic energy of the plates and the water they carry (added mass) plus the elastic
    energy of muscles and hinges [...] (J), for ``pos`` / ``v`` / ``w`` [..., plates, 3] (world)
    and ``quat`` [..., plates, 4]; ``rest_length`` [..., muscles] (m) defaults to the natural
    lengths. Gravity and buoyancy are left out (they cancel for neutrally buoyant plates)."""
    d = describe(fish)
    vl = quat_rotate(quat_conj(quat), v)
    wl = quat_rotate(quat_conj(quat), w)
    kinetic = 0.5 * (vl**2 * d.plate_body_mass).sum((-1, -2))
    kinetic = kinetic + 0.5 * np.einsum("...pi,pij,...pj->...", wl, d.plate_body_inertia, wl)
    length = muscle_lengths(d, pos, quat)
    rest = d.muscle_natural_length if rest_length is None else rest_length
    springs = 0.5 * (d.muscle_stiffness * (length - rest) ** 2).sum(-1)
    hinges = 0.5 * (d.joint_stiffness * hinge_angles(d, quat) ** 2).sum(-1)
    return kinetic + springs + hinges
