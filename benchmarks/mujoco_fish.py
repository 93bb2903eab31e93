"""The warpfish fish as a MuJoCo model, for a speed comparison (MuJoCo C on one CPU thread).

Mapping (every number comes from ``warpfish.build_model``, nothing is re-derived here):

- Plates -> bodies. Each MuJoCo body frame *is* the warpfish plate frame (origin at the centre
  of mass, x along the plate length, y along its normal, z along its height), so the body has
  ``<inertial pos="0 0 0">`` with the plate's mass and (diagonal) inertia, and one box geom of
  the plate's half-sizes. Rest poses come from ``Model.rest_poses()`` (fish frame placed by the
  scene's ``[fish]`` table); warpfish quaternions are (x, y, z, w), MuJoCo's (w, x, y, z).
- Joints -> kinematic tree. MuJoCo needs a tree, warpfish's joints form one closed loop, so:
  L1 is the root (``<freejoint/>``); R1 is a child of L1 without a joint (welded: the fixed nose
  joint is exact); L2..L6 hang under L1 and R2..R6 under R1, each through a ``<joint
  type="hinge">`` at the warpfish anchor (expressed in the child body's frame), about the hinge
  axis, with the scene's ``stiffness`` / ``damping`` and ``springref`` 0 (the straight pose). The
  fixed tail joint L6-R6 closes the loop as an ``<equality><weld/>`` (a full 6-D weld, anchored
  at the tail tip, relative pose taken from the reference configuration, ``solref`` 2 dt,
  ``solimp`` :data:`WELD_SOLIMP`); weld worked without trouble, so ``connect`` (which would
  free the rotation) is not used.
- Muscles -> 8 spatial tendons between sites at the warpfish anchors, with the muscle's
  ``stiffness``, ``damping`` and ``springlength`` = natural length (both ends of MuJoCo's
  dead-band set to it: a plain linear spring). The drive moves ``model.tendon_lengthspring``
  ([ntendon, 2] in MuJoCo 4.0.1), see :func:`set_rest_lengths`.
- Water (``fluid=True``): ``<option density viscosity>`` and ``fluidshape="ellipsoid"`` on every
  geom. MuJoCo's fluid models apply *no buoyancy* (checked in MuJoCo 4.0.1: a body at rest in
  the fluid accelerates at -g), so Archimedes is modelled with body ``gravcomp`` =
  rho_water V / m (= 1 for these neutrally buoyant plates): an upward force rho V g at the
  centre of mass, which is where warpfish puts the centre of buoyancy. Contacts are disabled
  (warpfish has none). Gravity is the scene's; the viscosity (0.0009 Pa s, water at 25 C) is
  not a warpfish parameter. A scene with ``[water] enabled = false`` gets no fluid either way.

What differs from warpfish (so trajectories are comparable only qualitatively):

- Water forces: MuJoCo's ellipsoid model (blunt and slender drag, angular drag, Kutta and
  Magnus lift on the ellipsoid inscribed in the box, default ``fluidcoef``) plus viscous
  terms, against warpfish's flat-plate pressure drag (C_D 1.98, Gauss quadrature over the
  plate, implicit) and skin friction. Buoyancy is the same (rho V g at the centre of mass).
- Dynamics: MuJoCo integrates 16 DOF in generalized coordinates (free joint + 10 hinges) with the
  loop closed by one soft weld constraint (solved each step by the constraint solver, so the
  tail shows a small, stiffness-dependent separation); warpfish integrates 12 free bodies
  (72 DOF) and closes all 12 joints by a direct solve each substep. Hinge and tendon springs are the
  same linear laws; MuJoCo's ``implicitfast`` treats joint and tendon damping and the fluid
  forces' velocity derivatives implicitly (the fluid derivatives make it ~4x slower than with
  the fluid off), ``Euler`` only joint damping.
- Timestep: the benchmark uses dt = 1 ms for both integrators; the scene's solver runs at
  0.5 ms with one Newton step of the joint solve per substep. At equal accuracy (the swimming
  speed within 1 % of each one's dt -> 0 limit, ``benchmarks/convergence.py``) warpfish needs
  1 ms, MuJoCo C's implicitfast 0.25 ms and Euler 0.5 ms (2026-12-22).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import mujoco
import numpy as np

import warpfish
from warpfish.geometry import quat_conj, quat_mul, quat_rotate
from warpfish.model import JOINT_HINGE
from warpfish.scene import Scene

__all__ = ["Drive", "LoopProbe", "driven_loop_error", "mjcf_from_scene", "set_rest_lengths", "steps_per_second"]


# The tail weld is a soft constraint. MuJoCo's default (solref 0.02 s, solimp 0.9 0.95) lets the
# tail tip open by 1.2 mm and 5 degrees under the drive; the stiffest time constant MuJoCo allows
# (2 dt, below which it clamps) with a high impedance keeps it to ~0.01 mm and ~1e-3 rad
# (warpfish's joints: < 0.05 mm at every substep, tests/test_accuracy.py).
WELD_SOLIMP = "0.99 0.999 0.001"


def _f(x: float) -> str:
    return f"{float(x):.17g}"


def _vec(v: np.ndarray) -> str:
    return " ".join(_f(x) for x in np.asarray(v, dtype=np.float64).ravel())


def _wxyz(q_xyzw: np.ndarray) -> np.ndarray:
    q = np.asarray(q_xyzw, dtype=np.float64)
    return np.array([q[3], q[0], q[1], q[2]])


def _tail_joint(model: warpfish.Model) -> int:
    """Index of the warpfish joint that closes the loop: the fixed joint L_n - R_n."""
    d = model.description
    for j in range(d.joint_count):
        if not d.hinge[j] and {int(d.joint_parent[j]), int(d.joint_child[j])} == set(d.tail):
            return j
    raise ValueError("no fixed joint between the last left and the last right plate")


def mjcf_from_scene(scene: Scene, integrator: str = "implicitfast", dt: float = 0.001, fluid: bool = True) -> str:
    """MJCF (XML string) of one fish of ``scene``; see the module docstring for the mapping.

    ``integrator`` is MuJoCo's ("Euler", "implicitfast", "implicit", "RK4"); ``dt`` (s) the
    timestep; ``fluid`` turns water (density, viscosity, ellipsoid fluid forces, buoyancy) on.
    """
    model = warpfish.build_model(scene, "cpu")
    fluid = fluid and model.water_enabled
    P = model.plate_count
    names = model.plate_names
    rest = model.rest_poses()[0]  # [P, 7] world, xyzw
    pos, quat = rest[:, :3], rest[:, 3:]
    size = np.asarray(model.plate_size, dtype=np.float64)
    mass = model.plate_mass.numpy().astype(np.float64)
    inertia = model.plate_inertia.numpy().astype(np.float64)
    volume = model.plate_volume.numpy().astype(np.float64)
    jt = model.joint_type.numpy()
    jp, jc = model.joint_parent.numpy(), model.joint_child.numpy()
    anchor_p, anchor_c = model.joint_anchor_parent.numpy(), model.joint_anchor_child.numpy()
    axis_p, axis_c = model.joint_axis_parent.numpy(), model.joint_axis_child.numpy()
    jk, jd = model.joint_stiffness.numpy(), model.joint_damping.numpy()
    tail = _tail_joint(model)

    # spanning tree from L1 over every joint but the tail one; an edge may run against the
    # warpfish parent -> child direction, then the hinge data of the other side are used
    children: dict[int, list[tuple[int, int]]] = {i: [] for i in range(P)}
    parent_of: dict[int, tuple[int, int]] = {}
    seen, stack = {0}, [0]
    while stack:
        b = stack.pop()
        for j in range(model.joint_count):
            if j == tail or b not in (jp[j], jc[j]):
                continue
            other = int(jc[j] if jp[j] == b else jp[j])
            if other in seen:
                continue
            seen.add(other)
            children[b].append((other, j))
            parent_of[other] = (b, j)
            stack.append(other)
    if len(seen) != P:
        raise ValueError("the joints (less the tail joint) do not connect every plate")

    sites: dict[int, list[str]] = {i: [] for i in range(P)}
    pa, pb = model.muscle_plate_a.numpy(), model.muscle_plate_b.numpy()
    ma, mb = model.muscle_anchor_a.numpy(), model.muscle_anchor_b.numpy()
    for k in range(model.muscle_count):
        sites[int(pa[k])].append(f'<site name="m{k}a" pos="{_vec(ma[k])}" size="0.001"/>')
        sites[int(pb[k])].append(f'<site name="m{k}b" pos="{_vec(mb[k])}" size="0.001"/>')

    g = np.asarray(model.gravity, dtype=np.float64)
    rho = float(model.water_density)

    def body_xml(i: int, depth: int) -> list[str]:
        ind = "  " * depth
        if i == 0:
            p_rel, q_rel = pos[i], quat[i]
        else:
            par = parent_of[i][0]
            q_inv = quat_conj(quat[par])
            p_rel, q_rel = quat_rotate(q_inv, pos[i] - pos[par]), quat_mul(q_inv, quat[i])
        gravcomp = f' gravcomp="{_f(rho * volume[i] / mass[i])}"' if fluid else ""
        out = [f'{ind}<body name="{names[i]}" pos="{_vec(p_rel)}" quat="{_vec(_wxyz(q_rel))}"{gravcomp}>']
        if i == 0:
            out.append(f'{ind}  <freejoint name="root"/>')
        else:
            j = parent_of[i][1]
            if jt[j] == JOINT_HINGE:
                forward = jc[j] == i
                anchor, axis = (anchor_c[j], axis_c[j]) if forward else (anchor_p[j], axis_p[j])
                out.append(
                    f'{ind}  <joint name="hinge{j}" type="hinge" pos="{_vec(anchor)}" axis="{_vec(axis)}" '
                    f'stiffness="{_f(jk[j])}" damping="{_f(jd[j])}" springref="0"/>'
                )
            # a fixed joint in the tree: no <joint>, the child is welded to its parent
        inr = inertia[i]
        off = np.abs(inr - np.diag(np.diag(inr))).max()
        if off <= 1e-9 * np.abs(inr).max():
            inert = f'diaginertia="{_vec(np.diag(inr))}"'
        else:
            inert = f'fullinertia="{_vec([inr[0, 0], inr[1, 1], inr[2, 2], inr[0, 1], inr[0, 2], inr[1, 2]])}"'
        out.append(f'{ind}  <inertial pos="0 0 0" mass="{_f(mass[i])}" {inert}/>')
        fs = ' fluidshape="ellipsoid"' if fluid else ""
        out.append(f'{ind}  <geom name="{names[i]}" type="box" size="{_vec(0.5 * size[i])}"{fs}/>')
        out += [f"{ind}  {s}" for s in sites[i]]
        for c, _ in children[i]:
            out += body_xml(c, depth + 1)
        out.append(f"{ind}</body>")
        return out

    nl, ks, cs = (getattr(model, k).numpy() for k in ("muscle_natural_length", "muscle_stiffness", "muscle_damping"))
    pair, sign = model.muscle_pair.numpy(), model.muscle_sign.numpy()
    tendons = [
        f'    <spatial name="p{int(pair[k])}_{"ab" if sign[k] > 0 else "cd"}" stiffness="{_f(ks[k])}" '
        f'damping="{_f(cs[k])}" springlength="{_f(nl[k])} {_f(nl[k])}" width="0.0005">'
        f'<site site="m{k}a"/><site site="m{k}b"/></spatial>'
        for k in range(model.muscle_count)
    ]

    # weld L_n (body1) to R_n (body2) at the tail tip, given in body2's frame
    b1, b2 = int(jp[tail]), int(jc[tail])
    weld_anchor = anchor_c[tail]
    water = f' density="{_f(rho)}" viscosity="0.0009"' if fluid else ' density="0" viscosity="0"'
    lines = [
        '<mujoco model="warpfish">',
        '  <compiler angle="radian" autolimits="true"/>',
        f'  <option timestep="{_f(dt)}" integrator="{integrator}" gravity="{_vec(g)}"{water}>',
        '    <flag contact="disable"/>',
        "  </option>",
        "  <worldbody>",
        *body_xml(0, 2),
        "  </worldbody>",
        "  <tendon>",
        *tendons,
        "  </tendon>",
        "  <equality>",
        "    <!-- the fixed tail joint closes the loop: a full weld (connect, position only, not needed) -->",
        f'    <weld name="tail" body1="{names[b1]}" body2="{names[b2]}" anchor="{_vec(weld_anchor)}"',
        f'          solref="{_f(2.0 * dt)} 1" solimp="{WELD_SOLIMP}"/>',
        "  </equality>",
        "</mujoco>",
    ]
    return "\n".join(lines) + "\n"


def set_rest_lengths(m: mujoco.MjModel, lengths: np.ndarray) -> None:
    """Set every tendon's spring length (m, [ntendon], warpfish muscle order) in place."""
    m.tendon_lengthspring[:] = np.asarray(lengths, dtype=np.float64)[:, None]


@dataclass
class Drive:
    """warpfish's open-loop drive: pair ``k`` gets ``u_k = s(2 pi f t - k phi)`` (``s`` = sign of
    sin for "square", sin for "sine"); a-b rests at ``L0 (1 + alpha u)``, c-d at ``L0 (1 - alpha u)``."""

    natural_length: np.ndarray  # [M] (m)
    signed_amplitude: np.ndarray  # [M] alpha * muscle_sign
    lag: np.ndarray  # [M] (rad) phase_lag * muscle_pair
    omega: float  # (rad/s)
    square: bool

    def __post_init__(self) -> None:
        # square wave: the two possible length tables, [M, 2] like ``tendon_lengthspring``
        self._high = np.repeat((self.natural_length * (1.0 + self.signed_amplitude))[:, None], 2, axis=1)
        self._low = np.repeat((self.natural_length * (1.0 - self.signed_amplitude))[:, None], 2, axis=1)
        self._in_phase = bool(np.all(self.lag == self.lag[0])) if len(self.lag) else True
        self._lag0 = float(self.lag[0]) if len(self.lag) else 0.0

    @classmethod
    def from_scene(cls, scene: Scene) -> Drive:
        model = warpfish.build_model(scene, "cpu")
        d = scene.drive
        return cls(
            natural_length=model.muscle_natural_length.numpy().astype(np.float64),
            signed_amplitude=float(d.amplitude) * model.muscle_sign.numpy().astype(np.float64),
            lag=float(d.phase_lag) * model.muscle_pair.numpy().astype(np.float64),
            omega=2.0 * np.pi * float(d.frequency),
            square=d.waveform == "square",
        )

    def lengths(self, t: float) -> np.ndarray:
        """Rest lengths [M] (m) at time ``t`` (s)."""
        u = np.sin(self.omega * t - self.lag)
        if self.square:
            u = np.where(u >= 0.0, 1.0, -1.0)
        return self.natural_length * (1.0 + self.signed_amplitude * u)

    def write(self, lengthspring: np.ndarray, t: float) -> None:
        """Write the rest lengths at ``t`` (s) into ``lengthspring`` ([M, 2], e.g. a view of
        ``MjModel.tendon_lengthspring``); the square wave with all pairs in phase (the paper's
        drive) is a single table copy."""
        if self.square and self._in_phase:
            lengthspring[:] = self._high if math.sin(self.omega * t - self._lag0) >= 0.0 else self._low
        else:
            lengthspring[:] = self.lengths(t)[:, None]


@dataclass
class LoopProbe:
    """Measures how well the tail weld holds: the tail tip as seen from L_n and from R_n."""

    body1: int
    body2: int
    anchor1: np.ndarray  # tail tip in body1's frame (m)
    anchor2: np.ndarray  # tail tip in body2's frame (m)
    rest_rel: np.ndarray  # [3, 3] rotation of body2 relative to body1 at rest

    @classmethod
    def create(cls, m: mujoco.MjModel, scene: Scene) -> LoopProbe:
        model = warpfish.build_model(scene, "cpu")
        j = _tail_joint(model)
        i1, i2 = int(model.joint_parent.numpy()[j]), int(model.joint_child.numpy()[j])
        rest = model.rest_poses()[0]
        return cls(
            body1=mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, model.plate_names[i1]),
            body2=mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, model.plate_names[i2]),
            anchor1=model.joint_anchor_parent.numpy()[j].astype(np.float64),
            anchor2=model.joint_anchor_child.numpy()[j].astype(np.float64),
            rest_rel=_rotmat(rest[i1, 3:]).T @ _rotmat(rest[i2, 3:]),
        )

    def error(self, d: mujoco.MjData) -> tuple[float, float]:
        """Tail-tip separation (m) and relative rotation error (rad) for ``d`` (after
        ``mj_forward`` or ``mj_step``, i.e. of the poses at the start of the last step)."""
        r1, r2 = d.xmat[self.body1].reshape(3, 3), d.xmat[self.body2].reshape(3, 3)
        p1 = d.xpos[self.body1] + r1 @ self.anchor1
        p2 = d.xpos[self.body2] + r2 @ self.anchor2
        err = self.rest_rel.T @ (r1.T @ r2)
        angle = float(np.arccos(np.clip(0.5 * (np.trace(err) - 1.0), -1.0, 1.0)))
        return float(np.linalg.norm(p1 - p2)), angle


def _rotmat(q_xyzw: np.ndarray) -> np.ndarray:
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, _wxyz(q_xyzw))
    return mat.reshape(3, 3)


def steps_per_second(
    scene: Scene,
    seconds: float = 2.0,
    integrator: str = "implicitfast",
    dt: float = 0.001,
    fluid: bool = True,
    drive: bool = True,
) -> float:
    """Wall-clock ``mj_step`` rate (steps/s) of one fish on one thread, after a short warm-up.

    With ``drive`` the tendon spring lengths are set before every step (one numpy evaluation
    and assignment); without it the steps run in batches of 100 inside MuJoCo.
    """
    m = mujoco.MjModel.from_xml_string(mjcf_from_scene(scene, integrator, dt, fluid))
    d = mujoco.MjData(m)
    lengthspring = m.tendon_lengthspring  # a view into the model
    drv = Drive.from_scene(scene)
    batch = 100

    def run_for(duration: float) -> int:
        steps = 0
        end = time.perf_counter() + duration
        if drive:
            while True:
                for _ in range(batch):
                    drv.write(lengthspring, d.time)
                    mujoco.mj_step(m, d)
                steps += batch
                if time.perf_counter() >= end:
                    return steps
        while True:
            mujoco.mj_step(m, d, batch)
            steps += batch
            if time.perf_counter() >= end:
                return steps

    run_for(min(0.2, 0.1 * seconds))  # warm-up
    t0 = time.perf_counter()
    steps = run_for(seconds)
    return steps / (time.perf_counter() - t0)


def driven_loop_error(scene: Scene, integrator: str = "implicitfast", dt: float = 0.001, seconds: float = 1.0):
    """Run the driven fish for ``seconds``; returns the largest tail separation (m) and rotation
    error (rad) of the loop closure, and the final ``(MjModel, MjData)``."""
    m = mujoco.MjModel.from_xml_string(mjcf_from_scene(scene, integrator, dt))
    d = mujoco.MjData(m)
    probe, drv = LoopProbe.create(m, scene), Drive.from_scene(scene)
    sep_max = ang_max = 0.0
    for _ in range(round(seconds / dt)):
        set_rest_lengths(m, drv.lengths(d.time))
        mujoco.mj_step(m, d)
        sep, ang = probe.error(d)
        sep_max, ang_max = max(sep_max, sep), max(ang_max, ang)
    if not np.all(np.isfinite(d.qpos)):
        raise RuntimeError(f"{integrator}: the simulation diverged")
    return sep_max, ang_max, m, d


def _main() -> None:
    scene = warpfish.load_scene("fukumoto2009.toml")
    wf = warpfish.build_model(scene, "cpu")
    m = mujoco.MjModel.from_xml_string(mjcf_from_scene(scene))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    print(f"MuJoCo {mujoco.__version__}: {m.nbody - 1} bodies, nq {m.nq}, nv {m.nv}, {m.ntendon} tendons, {m.neq} weld")

    ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n) for n in wf.plate_names]
    wf_mass = wf.plate_mass.numpy().astype(np.float64)
    print(f"total mass: warpfish {wf_mass.sum():.9f} kg, MuJoCo {m.body_mass.sum():.9f} kg")
    wf_inertia = np.diagonal(wf.plate_inertia.numpy().astype(np.float64), axis1=1, axis2=2)
    print(
        f"per plate: max |mass difference| {np.abs(m.body_mass[ids] - wf_mass).max():.1e} kg, "
        f"max |inertia difference| {np.abs(m.body_inertia[ids] - wf_inertia).max():.1e} kg m^2, "
        f"principal axes = plate axes: {np.allclose(m.body_iquat[ids], [1, 0, 0, 0])}"
    )
    hinge = m.jnt_type == mujoco.mjtJoint.mjJNT_HINGE
    print(
        f"hinges: {hinge.sum()}, stiffness {np.unique(m.jnt_stiffness[hinge])} N m/rad, "
        f"damping {np.unique(m.dof_damping[m.jnt_dofadr[hinge]])} N m s/rad"
    )

    nl = wf.muscle_natural_length.numpy().astype(np.float64)
    print("tendon length at rest vs natural length (m):")
    for k in range(m.ntendon):
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_TENDON, k)
        print(f"  {name}: {d.ten_length[k]:.9f}  {nl[k]:.9f}  diff {d.ten_length[k] - nl[k]:+.1e}")
    worst = float(np.abs(d.ten_length - nl).max())
    print(f"  max |difference| {worst:.1e} m ({'OK' if worst < 1e-6 else 'FAIL'}, tolerance 1e-6 m)")
    print(
        f"at rest (buoyancy = weight via gravcomp, springs relaxed): max |qacc| {np.abs(d.qacc).max():.1e} "
        "(from the ~1e-9 m tendon residuals of warpfish's float32 anchors)"
    )
    sep0, ang0 = LoopProbe.create(m, scene).error(d)
    print(f"loop closure at rest: {sep0:.1e} m, {ang0:.1e} rad")

    drv = Drive.from_scene(scene)
    buf = np.zeros((m.ntendon, 2))
    t_check = np.linspace(0.0, 1.0, 1001)
    mismatch = 0.0
    for t in t_check:
        drv.write(buf, t)
        mismatch = max(mismatch, float(np.abs(buf - drv.lengths(t)[:, None]).max()))
    print(f"drive: fast table path vs reference formula, max difference {mismatch:.1e} m")

    for integrator in ("implicitfast", "Euler"):
        sep, ang, _, dd = driven_loop_error(scene, integrator)
        print(
            f"{integrator:>12}: max loop closure error over 1 s driven (dt 1 ms): {sep * 1e3:.4f} mm, {ang:.1e} rad; "
            f"L1 moved {np.linalg.norm(dd.qpos[:3] - m.qpos0[:3]) * 1e3:.1f} mm"
        )

    print("speed (one thread, wall clock, 2 s each):")
    for integrator in ("implicitfast", "Euler"):
        for drive in (True, False):
            sps = steps_per_second(scene, 2.0, integrator, 0.001, True, drive)
            how = "driven, one mj_step per Python iteration" if drive else "undriven, mj_step(nstep=100)"
            print(f"  {integrator:>12}, fluid on, dt 1 ms, {how}: {sps:,.0f} steps/s")


if __name__ == "__main__":
    _main()
