"""The fish's outline: half-widths from the muscle natural lengths, and plate poses.

Body frame of one fish: +X from tail to nose (the heading), +Y to the fish's left, +Z up
(the hinge axis, along the plate height). The nose is at the origin, the tail tip at
``(-body_length, 0, 0)``. Node ``i`` of the left side is at ``(x_i, +h_i, 0)``, of the right side
at ``(x_i, -h_i, 0)``; ``h_0 = h_n = 0`` (nose, tail tip). Left plate ``i`` spans node ``i`` to
``i+1``; its mid-plane contains that segment.

Derivation (written out also in ``scenes/fukumoto2009.toml``): a muscle from the front end of
left plate ``i`` (node ``i``) to the rear end of the facing right plate (node ``i+1``) spans
``dx_i`` along X and ``h_i + h_{i+1}`` along Y, where ``dx_i^2 = w_i^2 - (h_i - h_{i+1})^2``
because the plate (length ``w_i``) is slanted. Its length is therefore

    L_i^2 = w_i^2 - (h_i - h_{i+1})^2 + (h_i + h_{i+1})^2 = w_i^2 + 4 h_i h_{i+1},

the same for both crossed springs. A muscle at its natural length ``L_i`` in the straight pose
fixes the product ``h_i h_{i+1} = (L_i^2 - w_i^2) / 4``; the chain of products leaves one
half-width (``head_half_width`` = ``h_{p0}`` at the front of the first muscle pair) free.
Half-widths outside the muscle chain are not fixed by any muscle; they are taken equal to the
nearest fixed one (for the paper's fish only ``h_1`` is free and the chain fixes ``h_2..h_5``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Outline", "fish_outline", "head_heading", "quat_from_matrix", "quat_rotate", "quat_mul", "quat_conj"]


@dataclass
class Outline:
    """Outline of one side. Arrays are float64, SI units.

    ``half_widths`` [n+1] (m): h at each node, nose first. ``node_x`` [n+1] (m): node X.
    ``widths`` [n] (m): plate lengths. ``body_length`` (m): nose to tail tip.
    """

    widths: np.ndarray
    half_widths: np.ndarray
    node_x: np.ndarray

    @property
    def body_length(self) -> float:
        return float(-self.node_x[-1])

    def nodes(self, side: int) -> np.ndarray:
        """Node positions [n+1, 3] (m, body frame); ``side`` +1 left, -1 right."""
        n = len(self.node_x)
        return np.stack([self.node_x, side * self.half_widths, np.zeros(n)], axis=1)


def fish_outline(
    widths: list[float], pair_plates: list[int], natural_lengths: list[float], free_half_width: float
) -> Outline:
    """Reconstruct the outline in which every muscle is at its natural length.

    ``widths`` [n] (m) plate lengths; ``pair_plates`` the plate index of each muscle pair;
    ``natural_lengths`` (m) one per pair; ``free_half_width`` (m) h at the front node of the
    first pair. Raises ``ValueError`` if a natural length is shorter than its plate or the
    resulting outline cannot be built from the plates (|h_i - h_{i+1}| > w_i).
    """
    w = np.asarray(widths, dtype=np.float64)
    n = len(w)
    h = np.full(n + 1, np.nan)
    h[0] = h[n] = 0.0
    first = pair_plates[0]
    if first == 0:
        raise ValueError("the first muscle pair cannot sit on the nose plate (its front half-width is 0)")
    h[first] = free_half_width
    for p, L in zip(pair_plates, natural_lengths, strict=True):
        prod = (L * L - w[p] * w[p]) / 4.0
        if prod <= 0.0:
            raise ValueError(f"natural length {L} of the pair on plate {p} must exceed the plate width {w[p]}")
        if np.isnan(h[p]):
            raise ValueError("muscle pairs must sit on consecutive plates so that the outline is determined")
        if p + 1 == n:
            raise ValueError("a muscle pair on the tail plate would need a zero half-width at the tail tip")
        h[p + 1] = prod / h[p]
    # nodes not fixed by a muscle: copy the nearest fixed value (front, then back)
    for i in range(1, n):
        if np.isnan(h[i]):
            j = i - 1
            h[i] = h[j]
    dh = np.diff(h)
    if np.any(np.abs(dh) >= w):
        bad = int(np.argmax(np.abs(dh) - w))
        raise ValueError(f"plate {bad} (width {w[bad]}) cannot span half-widths {h[bad]:.4f} -> {h[bad + 1]:.4f}")
    dx = np.sqrt(w * w - dh * dh)
    node_x = -np.concatenate([[0.0], np.cumsum(dx)])
    return Outline(widths=w, half_widths=h, node_x=node_x)


# --- small quaternion helpers (x, y, z, w), numpy, used by the builder and diagnostics ---


def quat_from_matrix(m: np.ndarray) -> np.ndarray:
    """Rotation matrix [3, 3] -> unit quaternion (x, y, z, w)."""
    t = np.trace(m)
    if t > 0:
        s = np.sqrt(t + 1.0) * 2
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2
        q = [0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s]
    elif m[1, 1] > m[2, 2]:
        s = np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2
        q = [(m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s]
    else:
        s = np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2
        q = [(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s]
    q = np.asarray(q)
    return q / np.linalg.norm(q)


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of (..., 4) xyzw quaternions."""
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def quat_conj(q: np.ndarray) -> np.ndarray:
    out = np.array(q, copy=True)
    out[..., :3] *= -1
    return out


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors v (..., 3) by unit quaternions q (..., 4) (broadcasting)."""
    u = q[..., :3]
    w = q[..., 3:4]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def head_heading(nose_quat: np.ndarray) -> np.ndarray:
    """Unit headings [..., 3] (world) of fish whose two nose plates have the orientations
    ``nose_quat`` [..., 2, 4] (x, y, z, w): minus the normalised sum of their x axes (each plate
    frame's x points tailward), the numpy form of ``head_frame`` in ``kernels/sensor.py``; NaN
    where the axes cancel."""
    ax = quat_rotate(np.asarray(nose_quat), np.array([1.0, 0.0, 0.0])).sum(axis=-2)
    with np.errstate(divide="ignore", invalid="ignore"):
        return -ax / np.linalg.norm(ax, axis=-1, keepdims=True)
