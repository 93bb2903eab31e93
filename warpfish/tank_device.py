"""The tanks of a batch on a device: :class:`DeviceTanks`, the kernels' ``Tank`` struct
(:mod:`warpfish.kernels.tank`) with its per-batch arrays, and the contact records."""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from warpfish.kernels.enums import TankWalls
from warpfish.kernels.tank import Tank

from .tank import TankLayout

__all__ = ["DeviceTanks", "alone"]


class DeviceTanks:
    """``layout``'s tanks (:class:`warpfish.tank.TankLayout`) with the contact constants of a
    scene's ``[tank]`` (``section``) for a batch of ``layout.fish_count`` fish of ``model``
    (:class:`warpfish.Model`), on its device. Every array is made here, so that no launch of the
    solver allocates or uploads anything (a CUDA graph capture records host-to-device copies
    from buffers that are gone when it replays).

    - ``kernel_tank``: the struct the kernels read;
    - ``couples``: whether the fish of a tank touch each other (more than one fish a tank and
      ``[tank] contact``): every fish then reads its tank mates' poses at each substep's start
      (whole tanks a thread block, or one launch a substep: :class:`warpfish.JointLoopSolver`);
    - ``contact_depth`` [fish] (m) and ``fish_contact`` [fish] (int): the deepest overlap of
      each fish's plates and whether it touched another fish, the most since :meth:`clear`;
    - ``scratch``: the solver's second state of the batch where it couples (None otherwise).
    """

    def __init__(self, layout: TankLayout, section, model):
        device = model.device
        self.layout = layout
        self.device = device
        n = layout.fish_count
        self.kernel_tank = _kernel_tank(layout, section.contact, section.contact_frequency, section.contact_damping,
                                        device)  # fmt: skip
        self.couples = layout.fish > 1 and bool(section.contact)
        self.contact_depth = wp.zeros(n, dtype=float, device=device)
        self.fish_contact = wp.zeros(n, dtype=int, device=device)
        # the solver's second state for one launch a substep (ping-pong)
        self.scratch = model.state(n) if self.couples else None

    @property
    def fish_count(self) -> int:
        return self.layout.fish_count

    def load(self, layout: TankLayout) -> None:
        """Take ``layout``'s posts and spheres into the arrays the kernels read (in place: a
        captured CUDA graph keeps reading them): a layout of the same fish per tank, walls,
        centre, size and as many tanks, posts and spheres; ``ValueError`` otherwise."""
        old = self.layout
        same = (layout.fish, layout.walls, layout.tanks) == (old.fish, old.walls, old.tanks)
        same = same and np.array_equal(layout.centre, old.centre) and np.array_equal(layout.size, old.size)
        if not same or layout.cylinders.shape != old.cylinders.shape or layout.spheres.shape != old.spheres.shape:
            raise ValueError("a tank layout of other walls, size or shape than the device's")
        cyl, sph = _relative(layout)
        self.kernel_tank.cylinders.assign(cyl.astype(np.float32))
        self.kernel_tank.spheres.assign(sph.astype(np.float32))
        self.layout = layout

    def clear(self) -> None:
        """Start new contact records."""
        self.contact_depth.zero_()
        self.fish_contact.zero_()


def _relative(layout: TankLayout) -> tuple[np.ndarray, np.ndarray]:
    """The posts and spheres of ``layout`` relative to the tanks' centre (radii as they are)."""
    cyl = layout.cylinders.copy()
    cyl[..., :2] -= layout.centre[:2]
    sph = layout.spheres.copy()
    sph[..., :3] -= layout.centre
    return cyl, sph


def _kernel_tank(layout: TankLayout, contact: bool, frequency: float, damping_ratio: float, device) -> Tank:
    """The kernels' :class:`~warpfish.kernels.tank.Tank` of ``layout`` on ``device``: its walls
    and obstacles relative to the tanks' centre, the contact spring of ``frequency`` (Hz) and
    ``damping_ratio``, fish-fish contact on where ``contact``, room for each fish's bounding
    sphere."""
    k = Tank()
    k.fish = layout.fish
    k.walls = int(TankWalls.parse(layout.walls))
    centre = layout.centre
    k.centre = wp.vec3d(*centre)
    half = 0.5 * layout.size
    if layout.walls == "cylinder":
        half = np.array([half[0], half[0], half[2]])
    k.half_size = wp.vec3(*half)
    k.post_half_height = float(half[2])
    cyl, sph = _relative(layout)
    k.cylinders = wp.array(cyl.astype(np.float32), dtype=wp.vec3, device=device)
    k.spheres = wp.array(sph.astype(np.float32), dtype=wp.vec4, device=device)
    k.fish_contact = int(bool(contact))
    omega = 2.0 * math.pi * float(frequency)
    k.omega2 = omega * omega
    k.damping = 2.0 * float(damping_ratio) * omega
    k.bound = wp.zeros(layout.fish_count, dtype=wp.vec4, device=device)
    return k


OPEN_WATER = TankLayout(fish=1, walls="none", centre=np.zeros(3), size=np.ones(3), cylinders=np.zeros((1, 0, 3)),
                        spheres=np.zeros((1, 0, 4)), index=[0])  # fmt: skip
"""One fish alone in open water: no walls, no obstacles, no tank mates (the kernels compute no
contact for it, whatever the batch: a fish's tank is ``fish // 1`` and tank 0's obstacles are
read by none)."""

_ALONE: dict[str, tuple] = {}


def alone(device: wp.context.Device) -> tuple:
    """(struct, contact_depth, fish_contact) for fish that swim alone in open water
    (:data:`OPEN_WATER`): the kernels then compute no contact; one per device."""
    key = device.alias
    if key not in _ALONE:
        k = _kernel_tank(OPEN_WATER, False, 0.0, 0.0, device)
        _ALONE[key] = (k, wp.zeros(1, dtype=float, device=device), wp.zeros(1, dtype=int, device=device))
    return _ALONE[key]
