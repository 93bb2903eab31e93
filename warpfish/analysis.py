"""Measurements on trajectories (host side, numpy, float64).

Shapes: ``pos`` [F, fish, plates, 3] (m), ``quat`` [F, fish, plates, 4] (xyzw).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .geometry import quat_conj, quat_mul, quat_rotate
from .model import JOINT_HINGE, Model
from .simulate import Trajectory

__all__ = [
    "SwimSummary",
    "hinge_angles",
    "joint_errors",
    "mechanical_energy",
    "muscle_lengths",
    "outline_nodes",
    "summarize",
]


def plate_ends(traj: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """Front and rear ends of every plate's mid-line [F, fish, plates, 3] (m, world)."""
    half = np.zeros((len(traj.plate_names), 3))
    half[:, 0] = 0.5 * traj.plate_size[:, 0]
    front = traj.plate_pos - quat_rotate(traj.plate_quat, np.broadcast_to(half, traj.plate_pos.shape))
    rear = traj.plate_pos + quat_rotate(traj.plate_quat, np.broadcast_to(half, traj.plate_pos.shape))
    return front, rear


def outline_nodes(traj: Trajectory) -> np.ndarray:
    """The closed outline [F, fish, 2n+1, 3]: left side nose to tail tip, then the right side
    back to the nose (plates ``L*`` then ``R*`` as built by :mod:`warpfish.fish`)."""
    front, rear = plate_ends(traj)
    n = len(traj.plate_names) // 2
    left = np.concatenate([front[:, :, :n], rear[:, :, n - 1 : n]], axis=2)
    right = np.concatenate([front[:, :, n:], rear[:, :, -1:]], axis=2)
    return np.concatenate([left, right[:, :, ::-1][:, :, 1:]], axis=2)


def joint_errors(model: Model, pos: np.ndarray, quat: np.ndarray) -> np.ndarray:
    """Joint separation |anchor_child - anchor_parent| [..., joints] (m) for poses
    ``pos`` [..., plates, 3], ``quat`` [..., plates, 4]."""
    par = model.joint_parent.numpy()
    chi = model.joint_child.numpy()
    ap = model.joint_anchor_parent.numpy().astype(np.float64)
    ac = model.joint_anchor_child.numpy().astype(np.float64)
    pp = pos[..., par, :] + quat_rotate(quat[..., par, :], np.broadcast_to(ap, pos[..., par, :].shape))
    pc = pos[..., chi, :] + quat_rotate(quat[..., chi, :], np.broadcast_to(ac, pos[..., chi, :].shape))
    return np.linalg.norm(pc - pp, axis=-1)


def hinge_angles(model: Model, quat: np.ndarray) -> np.ndarray:
    """Signed hinge angles [..., joints] (rad, 0 for fixed joints) for ``quat`` [..., plates, 4],
    as :func:`warpfish.kernels.hinges.hinge_angle` computes them."""
    par, chi = model.joint_parent.numpy(), model.joint_child.numpy()
    rel = model.joint_rel_rest.numpy().astype(np.float64)
    axis = model.joint_axis_child.numpy().astype(np.float64)
    qp, qc = quat[..., par, :], quat[..., chi, :]
    err = quat_mul(np.broadcast_to(quat_conj(rel), qp.shape), quat_mul(quat_conj(qp), qc))
    theta = 2.0 * np.arctan2((err[..., :3] * axis).sum(-1), err[..., 3])
    return np.where(model.joint_type.numpy() == JOINT_HINGE, theta, 0.0)


def muscle_lengths(model: Model, pos: np.ndarray, quat: np.ndarray) -> np.ndarray:
    """Anchor-to-anchor length of every muscle [..., muscles] (m) for poses ``pos``
    [..., plates, 3] and ``quat`` [..., plates, 4]."""
    a, b = model.muscle_plate_a.numpy(), model.muscle_plate_b.numpy()
    ra = quat_rotate(
        quat[..., a, :], np.broadcast_to(model.muscle_anchor_a.numpy().astype(np.float64), pos[..., a, :].shape)
    )
    rb = quat_rotate(
        quat[..., b, :], np.broadcast_to(model.muscle_anchor_b.numpy().astype(np.float64), pos[..., b, :].shape)
    )
    return np.linalg.norm(pos[..., b, :] + rb - pos[..., a, :] - ra, axis=-1)


def mechanical_energy(
    model: Model, pos: np.ndarray, quat: np.ndarray, v: np.ndarray, w: np.ndarray, rest_length: np.ndarray | None = None
) -> np.ndarray:
    """Kinetic energy of the plates and the water they carry (added mass) plus the elastic
    energy of muscles and hinges [...] (J), for ``pos`` / ``v`` / ``w`` [..., plates, 3] (world)
    and ``quat`` [..., plates, 4]; ``rest_length`` [..., muscles] (m) defaults to the natural
    lengths. Gravity and buoyancy are left out (they cancel for neutrally buoyant plates)."""
    inv_m = model.plate_body_inv_mass.numpy().astype(np.float64)
    inertia = model.plate_body_inertia.numpy().astype(np.float64)
    vl = quat_rotate(quat_conj(quat), v)
    wl = quat_rotate(quat_conj(quat), w)
    kinetic = 0.5 * (vl**2 / inv_m).sum((-1, -2)) + 0.5 * np.einsum("...pi,pij,...pj->...", wl, inertia, wl)
    length = muscle_lengths(model, pos, quat)
    rest = model.muscle_natural_length.numpy() if rest_length is None else rest_length
    springs = 0.5 * (model.muscle_stiffness.numpy() * (length - rest) ** 2).sum(-1)
    hinges = 0.5 * (model.joint_stiffness.numpy() * hinge_angles(model, quat) ** 2).sum(-1)
    return kinetic + springs + hinges


@dataclass
class SwimSummary:
    """Per-fish figures over an analysis window.

    ``head_amplitude`` / ``tail_amplitude`` (m): peak-to-peak lateral excursion of the nose
    and of the tail tip relative to the centre of mass, across the swimming direction;
    ``speed`` (m/s) and ``speed_bl`` (body lengths/s): mean centre-of-mass speed along the
    initial heading; ``joint_error`` (m): largest joint separation over the recorded frames
    (the substeps between them are not looked at)."""

    head_amplitude: np.ndarray
    tail_amplitude: np.ndarray
    speed: np.ndarray
    speed_bl: np.ndarray
    joint_error: np.ndarray

    @property
    def amplitude_ratio(self) -> np.ndarray:
        return self.tail_amplitude / np.maximum(self.head_amplitude, 1e-12)


def summarize(traj: Trajectory, model: Model, window: float | None = None) -> SwimSummary:
    """Figures over the last ``window`` seconds (default: the second half of the run)."""
    t = traj.time
    window = 0.5 * t[-1] if window is None else window
    sel = t >= t[-1] - window - 1e-12
    mass = model.plate_mass.numpy().astype(np.float64)
    com = np.einsum("fnpc,p->fnc", traj.plate_pos, mass) / mass.sum()
    nodes = outline_nodes(traj)
    n = len(traj.plate_names) // 2
    nose, tail = nodes[:, :, 0], nodes[:, :, n]
    # heading of each fish at the start: from the tail tip to the nose
    head0 = nose[0] - tail[0]
    head0[:, 2] = 0.0
    head0 /= np.linalg.norm(head0, axis=-1, keepdims=True)
    lateral = np.stack([-head0[:, 1], head0[:, 0], np.zeros(len(head0))], axis=-1)

    def ptp_lateral(point: np.ndarray) -> np.ndarray:
        y = np.einsum("fnc,nc->fn", point[sel] - com[sel], lateral)
        return y.max(axis=0) - y.min(axis=0)

    duration = t[sel][-1] - t[sel][0]
    disp = np.einsum("nc,nc->n", com[sel][-1] - com[sel][0], head0)
    speed = disp / max(duration, 1e-12)
    err = joint_errors(model, traj.plate_pos, traj.plate_quat).max(axis=(0, 2))
    bl = model.body_length if model.body_length > 0 else 1.0
    return SwimSummary(ptp_lateral(nose), ptp_lateral(tail), speed, speed / bl, err)
