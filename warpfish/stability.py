"""The longest substep the body's springs allow: a scene check, derived from the substep itself.

A substep (:mod:`warpfish.kernels.substep`) integrates the muscle and hinge forces explicitly
(symplectic Euler: ``v' = v + dt M^-1 F(x, v)``, ``x' = x + dt v'``), the water's drag
implicitly and the joints by a direct Newton solve of the whole joint loop
(:mod:`warpfish.kernels.joints`). The explicit part is stable only while ``dt`` is
short against the fastest spring mode. Linearised at the rest pose, with ``S = M^-1/2 K M^-1/2``
and ``D = M^-1/2 C M^-1/2`` (``K``, ``C`` the stiffness and damping of every muscle and hinge,
``M`` every plate's mass and inertia, added mass included, as the kernel divides by them), one
substep maps the plates' (displacement, velocity) by

    A = [[I - dt^2 S, dt (I - dt D)], [-dt S, I - dt D]],

and the step is stable when A's spectral radius is at most 1 (without damping: ``omega_max dt
< 2``, ``omega_max^2`` the largest eigenvalue of ``S``). The joints are left out: constraints
can only lower the fastest frequency (the Rayleigh quotient over a subspace), so the bound of
the free plates is a sufficient one; the drag, quadratic in the velocity, adds nothing at rest
and is left out too. Measured on the paper's fish in air without gravity (the least damped
case; ``tests/test_stability.py``, every plate kicked): the bound is dt < 4.12 ms at the shipped
stiffnesses; the fish stays finite at 0.98 and at 1.5 times it and blows up at twice it (the
joints make it more stable than the free plates: the bound is sufficient, not tight); at dt =
0.5 ms the bound on the muscle stiffness is 25,900 N/m, three times that still runs, five
times blows up.

``check_springs(scene, default_dt)`` runs in the scene check (when a :class:`warpfish.scene.Scene`
is made), on the springs of the scene's layout (:func:`scene_spring_system`, from
:mod:`warpfish.layout`: no fish is built, so the check needs neither Warp nor the builder;
:func:`spring_system` gives the same for a :class:`~warpfish.builder.ModelBuilder`), and
names the key to change: ``[solver] dt`` when the springs would be stable at the default
substep (0.5 ms), else the muscles' or hinges' stiffness or damping that needs the smallest
change to make the step stable (of those that can alone), else ``[solver] dt``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .geometry import quat_rotate
from .layout import fish_joints, fish_muscles, fish_plates, plate_mesh
from .mass import body_inertia, body_mass, box_mass_properties, water_added_mass

__all__ = ["SpringSystem", "check_springs", "scene_spring_system", "spring_system"]

TOLERANCE = 1e-9
"""Spectral radius above 1 + this counts as growth (undamped modes sit on |z| = 1 to ~1e-15)."""


@dataclass
class SpringSystem:
    """The linearised springs of one fish: ``B`` [r, s] (mass-weighted spring directions in an
    orthonormal basis of their span), ``stiffness`` and ``damping`` [s] per spring, and
    ``is_muscle`` [s] (False: a hinge). ``lightest_plate`` (kg)."""

    B: np.ndarray
    stiffness: np.ndarray
    damping: np.ndarray
    is_muscle: np.ndarray
    lightest_plate: float

    def spectral_radius(self, dt: float, muscles: tuple[float, float] = (1.0, 1.0),
                        hinges: tuple[float, float] = (1.0, 1.0)) -> float:  # fmt: skip
        """Spectral radius of one substep ``dt`` (s), with the muscles' and the hinges'
        (stiffness, damping) scaled by the factors given."""
        scale_k = np.where(self.is_muscle, muscles[0], hinges[0])
        scale_c = np.where(self.is_muscle, muscles[1], hinges[1])
        k, c = self.stiffness * scale_k, self.damping * scale_c
        keep = (k > 0) | (c > 0)  # a spring with neither leaves a (harmless) drift mode
        if not keep.any():
            return 1.0
        B = self.B[:, keep]
        S, D = (B * k[keep]) @ B.T, (B * c[keep]) @ B.T
        ev, V = np.linalg.eigh(S + D)
        V = V[:, ev > 1e-12 * ev.max()]  # the springs' span: elsewhere the map is the identity
        S, D = V.T @ S @ V, V.T @ D @ V
        eye = np.eye(len(S))
        A = np.block([[eye - dt * dt * S, dt * (eye - dt * D)], [-dt * S, eye - dt * D]])
        return float(np.abs(np.linalg.eigvals(A)).max())

    def stable(self, dt: float, **scales: tuple[float, float]) -> bool:
        return self.spectral_radius(dt, **scales) <= 1.0 + TOLERANCE

    def max_dt(self) -> float:
        """The longest stable substep (s), to 0.1 %."""
        lo, hi = 0.0, 1e-3
        while self.stable(hi) and hi < 1e3:
            lo, hi = hi, 2.0 * hi
        return _bisect(lambda h: self.stable(h), lo, hi)

    def max_scale(self, dt: float, part: str, which: int) -> float:
        """The largest factor on the ``part`` ("muscles" or "hinges") stiffness (``which`` 0)
        or damping (1) that is stable at ``dt``."""

        def ok(f: float) -> bool:
            scale = [1.0, 1.0]
            scale[which] = f
            return self.stable(dt, **{part: tuple(scale)})

        lo, hi = 0.0, 1.0
        while ok(hi) and hi < 1e30:
            lo, hi = hi, 2.0 * hi
        return _bisect(ok, lo, hi)


def _bisect(ok, lo: float, hi: float) -> float:
    """The boundary between ``ok(lo)`` and not ``ok(hi)``, to 0.1 % of it."""
    while hi - lo > 1e-3 * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


def _duration(seconds: float) -> str:
    return f"{seconds * 1000:.3g} ms" if seconds >= 1e-4 else f"{seconds:.3g} s"


def _rotation(q: np.ndarray) -> np.ndarray:
    return np.stack([quat_rotate(q, e) for e in np.eye(3)], axis=1)


def spring_system(builder) -> SpringSystem:
    """The linearised springs of the fish in ``builder`` (a :class:`~warpfish.builder.ModelBuilder`,
    its rest pose)."""
    props = [pl.mass_properties() for pl in builder.plates]
    rot = [_rotation(pl.quat) for pl in builder.plates]
    muscles = [(mu["muscle_plate_a"], mu["muscle_plate_b"], rot[mu["muscle_plate_a"]] @ mu["muscle_anchor_a"],
                rot[mu["muscle_plate_b"]] @ mu["muscle_anchor_b"], mu["muscle_stiffness"], mu["muscle_damping"])
               for mu in builder.muscles]  # fmt: skip
    hinges = [(jt["joint_parent"], jt["joint_child"], rot[jt["joint_child"]] @ jt["joint_axis_child"],
               jt["joint_stiffness"], jt["joint_damping"]) for jt in builder.joints]  # fmt: skip
    return _spring_system(
        [pl.pos for pl in builder.plates], rot, [p[0] for p in props], [p[1] for p in props],
        water_added_mass([pl.size for pl in builder.plates], builder.water), muscles, hinges,
    )  # fmt: skip


def scene_spring_system(scene) -> SpringSystem:
    """The linearised springs of the scene's fish (its rest pose), from its layout
    (:mod:`warpfish.layout`) without building it: the plates' mass properties as the builder
    gives them (a box's in closed form, a mesh file's from trimesh)."""
    b = scene.body
    outline, plates = fish_plates(scene)
    pos, rot, masses, inertias = [], [], [], []
    for k, pl in enumerate(plates):
        quat = np.asarray(pl["quat"], float) / np.linalg.norm(pl["quat"])
        centre = np.asarray(pl["pos"], float)
        mesh = plate_mesh(scene, k)
        if mesh is None:
            mass, inertia = box_mass_properties(pl["size"], b.plate_density)
        else:  # as ModelBuilder.add_plate: the plate frame sits at the mesh's centre of mass
            mesh = mesh.copy()
            mesh.density = b.plate_density
            centre = centre + quat_rotate(quat, np.asarray(mesh.center_mass, float))
            mass, inertia = float(mesh.mass), np.asarray(mesh.moment_inertia, dtype=np.float64)
        pos.append(centre), rot.append(_rotation(quat)), masses.append(mass), inertias.append(inertia)
    muscles = [(m["plate_a"], m["plate_b"], np.asarray(m["point_a"], float) - pos[m["plate_a"]],
                np.asarray(m["point_b"], float) - pos[m["plate_b"]], m["stiffness"], m["damping"])
               for m in fish_muscles(scene, outline)]  # fmt: skip
    hinges = [(j["parent"], j["child"], np.asarray(j["axis"], float) / np.linalg.norm(j["axis"]), j["stiffness"],
               j["damping"]) for j in fish_joints(scene, outline)]  # fmt: skip
    return _spring_system(pos, rot, masses, inertias, water_added_mass([pl["size"] for pl in plates], scene.water),
                          muscles, hinges)  # fmt: skip


def _spring_system(pos, rot, masses, inertias, added, muscles, hinges) -> SpringSystem:
    """The springs of plates at ``pos`` [P] (m), turned by ``rot`` [P] (plate -> fish frame),
    of ``masses`` [P] (kg) and ``inertias`` [P] ([3, 3], plate frame) with the water's
    ``added`` (mass [P], inertia [P, 3]); ``muscles`` ``(plate_a, plate_b, lever_a, lever_b,
    stiffness, damping)`` (levers from the plates' centres, fish frame), ``hinges`` ``(parent,
    child, axis, stiffness, damping)`` (axis in the fish frame)."""
    P = len(pos)
    mass = body_mass(np.asarray(masses, dtype=np.float64), added[0])  # as the kernel divides by them
    inertia = body_inertia(np.asarray(inertias, dtype=np.float64).reshape(P, 3, 3), added[1])
    w_half = np.zeros((6 * P, 6 * P))  # M^-1/2, world frame, [translation, rotation] per plate
    for i in range(P):
        R = rot[i]
        inv_m = 1.0 / mass[i]
        w_half[6 * i : 6 * i + 3, 6 * i : 6 * i + 3] = R @ np.diag(np.sqrt(inv_m)) @ R.T
        ev, V = np.linalg.eigh(inertia[i])
        w_half[6 * i + 3 : 6 * i + 6, 6 * i + 3 : 6 * i + 6] = R @ V @ np.diag(ev**-0.5) @ V.T @ R.T
    rows, k, c, muscle = [], [], [], []
    for a, b, ra, rb, stiffness, damping in muscles:
        d = pos[b] + rb - pos[a] - ra
        n = d / max(float(np.linalg.norm(d)), 1e-12)
        J = np.zeros(6 * P)  # d(length) / d(displacement, rotation) of both plates
        J[6 * a : 6 * a + 3], J[6 * a + 3 : 6 * a + 6] = -n, -np.cross(ra, n)
        J[6 * b : 6 * b + 3], J[6 * b + 3 : 6 * b + 6] = n, np.cross(rb, n)
        rows.append(J), k.append(stiffness), c.append(damping), muscle.append(True)
    for parent, child, axis, stiffness, damping in hinges:
        if not (stiffness or damping):
            continue
        J = np.zeros(6 * P)  # d(hinge angle) / d(rotation of child and parent)
        J[6 * child + 3 : 6 * child + 6] += axis
        J[6 * parent + 3 : 6 * parent + 6] -= axis
        rows.append(J), k.append(stiffness), c.append(damping), muscle.append(False)
    if not rows:
        B = np.zeros((0, 0))
    else:
        G = w_half @ np.asarray(rows).T  # [6P, s]
        U, s, _ = np.linalg.svd(G, full_matrices=False)
        B = U[:, s > 1e-12 * s.max()].T @ G  # [r, s], r = rank of the springs' directions
    return SpringSystem(B, np.asarray(k, float), np.asarray(c, float), np.asarray(muscle, bool), float(min(masses)))


_VERDICTS: dict[tuple, tuple[str, str, str] | None] = {}
KNOBS = (
    ("muscles", "muscles", "stiffness", "N/m", 0),
    ("muscles", "muscles", "damping", "N s/m", 1),
    ("hinges", "joints", "hinge_stiffness", "N m/rad", 0),
    ("hinges", "joints", "hinge_damping", "N m s/rad", 1),
)
"""(part, table, key, unit, 0 stiffness / 1 damping) of each spring parameter a refusal may name."""


def check_springs(scene, default_dt: float) -> None:
    """Refuse a scene whose springs the substep cannot integrate (see the module docstring):
    a :class:`~warpfish.scene.SceneError` naming the key to change, with the limit.
    ``default_dt`` (s): the scene's default ``[solver] dt``."""
    key = (scene.body, scene.joints, scene.muscles, scene.water, scene.solver.dt, default_dt)  # hashable
    if key not in _VERDICTS:
        _VERDICTS[key] = _verdict(scene, default_dt)
    verdict = _VERDICTS[key]
    if verdict is not None:
        raise scene.error(*verdict)


def _verdict(scene, default_dt: float) -> tuple[str, str, str] | None:
    dt = scene.solver.dt
    system = scene_spring_system(scene)
    if system.stable(dt):
        return None
    mu, jt = scene.muscles, scene.joints
    springs = (
        f"muscles {mu.stiffness:g} N/m and {mu.damping:g} N s/m, hinges {jt.hinge_stiffness:g} N m/rad and "
        f"{jt.hinge_damping:g} N m s/rad, lightest plate {system.lightest_plate * 1000:.3g} g"
    )
    if dt > default_dt and system.stable(default_dt):
        limit = system.max_dt()
        return ("solver", "dt", f"{dt:g} s is too long for the explicit spring step of this body ({springs}): "
                f"stable only for dt < {_duration(limit)}")  # fmt: skip
    # the springs themselves: of the four knobs that alone could make the step stable (set to
    # zero), the one that needs the smallest change
    best = None
    for part, table, name, unit, which in KNOBS:
        off = [1.0, 1.0]
        off[which] = 0.0
        if not system.stable(dt, **{part: tuple(off)}):
            continue
        scale = system.max_scale(dt, part, which)
        if best is None or scale > best[0]:
            best = (scale, table, name, unit)
    if best is not None:
        scale, table, name, unit = best
        value = getattr(getattr(scene, table), name)
        return (table, name, f"{value:g} {unit} cannot be integrated at [solver] dt = {dt:g} s: the explicit "
                f"spring step of this body ({springs}) is stable up to {scale * value:.3g} {unit} at this dt "
                f"(or, at this value, for dt < {_duration(system.max_dt())})")  # fmt: skip
    return ("solver", "dt", f"{dt:g} s is too long for the explicit spring step of this body ({springs}): "
            f"stable only for dt < {_duration(system.max_dt())}")  # fmt: skip
