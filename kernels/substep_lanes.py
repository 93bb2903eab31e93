"""``simulate_fish_lanes``: the substeps of :mod:`.substep` with a block of threads per group
of ``FISH_PER_BLOCK`` fish (threads ``block_id, lane``), the fish's plates in shared memory,
and each half of a red-black joint pass spread over the lanes, one joint per lane.

Why: the one-thread-per-fish kernel projects the 12 joints of a pass one after another, each
depending on the last, with the plates in a per-thread local-memory frame (4.6 KB on sm_90,
``benchmarks/flops.py --ptx``). Here the even joints of a pass (which share no plate) are
projected at once, then the odd ones, so the dependency chain of a pass is 2 projections
instead of 12, and the plates live in shared memory instead of local memory.

Layout: block ``b`` holds fish ``b * FISH_PER_BLOCK + f``; plate ``i`` of its fish ``f`` is
slot ``f * PLATE_CAPACITY + i`` of three shared tiles: its state (``PlateState``: position,
orientation, linear and angular velocity, 13 floats, so that an update is one write and one
barrier), its load (``wp.spatial_vector``: force on top, torque below) and its world inverse
inertia (``wp.mat33``). Each phase of a substep is a set of independent
work items, dealt to the lanes in rounds (item ``round * block_dim + lane``):

- loads, one item per plate: its weight, then the muscles, then the hinges that act on it,
  each in index order (the order of :func:`.integrate.accumulate_loads`);
- predict, one item per plate (:func:`.integrate.predict_plate`, then its world inverse inertia);
- each half of each joint pass, one item per joint of that colour (:func:`.joints.project_joint`);
- after the passes, one item per plate: its orientation renormalised.

An item writes only its own slots, with ``wp.tile_scatter_masked``, which ends in a block
barrier; every lane makes the same calls, so the phases are separated by barriers and no item
reads a slot that another item of its phase writes. The result therefore does not depend on
``block_dim`` (on the CPU, where Warp runs one lane per block, one lane works through every
item) and it is the one-thread kernel's with ``joint_order = red_black``: the same functions
in the same order (bit for bit on the CPU, ``tests/test_lanes.py``).

Requires a joint numbering in which no two joints of the same parity share a plate (the
fish's loop, numbered round it; :class:`warpfish.XPBDSolver` checks).
"""

import warp as wp

from .drive import drive_rest_length
from .fish_model import JOINT_HINGE, FishModel
from .hinges import hinge_torque
from .integrate import PLATE_CAPACITY, muscle_load, plate_weight, predict_plate
from .joints import project_joint
from .rigid import world_inv_inertia

wp.set_module_options({"enable_backward": False})

FISH_PER_BLOCK = 16
"""Fish per block (shared memory: 16 x 16 slots x (52 + 24 + 36) B = 28 KiB a block)."""
SLOTS = FISH_PER_BLOCK * PLATE_CAPACITY
LANES_BLOCK_DIM = 96
"""Default threads per block on CUDA: one per even joint of the block's 16 fish (6 each)."""


PlateState = wp.types.vector(length=13, dtype=wp.float32)
"""One plate in shared memory: x (m), q (x, y, z, w), v (m/s), w (rad/s), world frame."""


@wp.func
def pack_plate(x: wp.vec3, q: wp.quat, v: wp.vec3, w: wp.vec3) -> PlateState:
    return PlateState(x[0], x[1], x[2], q[0], q[1], q[2], q[3], v[0], v[1], v[2], w[0], w[1], w[2])


@wp.func
def plate_x(s: PlateState) -> wp.vec3:
    return wp.vec3(s[0], s[1], s[2])


@wp.func
def plate_q(s: PlateState) -> wp.quat:
    return wp.quat(s[3], s[4], s[5], s[6])


@wp.func
def plate_v(s: PlateState) -> wp.vec3:
    return wp.vec3(s[7], s[8], s[9])


@wp.func
def plate_w(s: PlateState) -> wp.vec3:
    return wp.vec3(s[10], s[11], s[12])


@wp.func
def plate_item(r: int, lanes: int, lane: int, n_plates: int, fish0: int, fish_count: int):
    """This lane's work item in round ``r`` of a per-plate phase: the fish ``f`` of the block,
    its plate ``i``, whether the item exists (``active``) and its slot (clamped into the tiles,
    so that an inactive lane still names a valid slot for ``wp.tile_scatter_masked``)."""
    item = r * lanes + lane
    f = item // n_plates
    i = item - f * n_plates
    active = item < FISH_PER_BLOCK * n_plates and fish0 + f < fish_count
    slot = wp.min(f * PLATE_CAPACITY + i, SLOTS - 1)
    return f, i, active, slot


@wp.func
def rest_length_of(
    fish: int,
    mu: int,
    time: float,
    m: FishModel,
    drive_waveform: int,
    drive_frequency: wp.array(dtype=float),
    drive_amplitude: wp.array(dtype=float),
    drive_phase_lag: wp.array(dtype=float),
    muscle_rest_length: wp.array2d(dtype=float),
) -> float:
    """Rest length (m) of muscle ``mu`` of ``fish`` at ``time``: the drive's, or the control's."""
    if drive_waveform < 0:
        return muscle_rest_length[fish, mu]
    return drive_rest_length(
        time,
        drive_waveform,
        drive_frequency[fish],
        drive_amplitude[fish],
        drive_phase_lag[fish],
        m.muscle_pair[mu],
        m.muscle_sign[mu],
        m.muscle_natural_length[mu],
    )


@wp.kernel
def simulate_fish_lanes(
    # model in
    m: FishModel,
    # solver
    dt: float,
    substeps: int,
    iterations: int,
    # drive in (drive_waveform < 0: no drive, rest lengths from the control)
    drive_waveform: int,
    drive_step: wp.array(dtype=int),
    drive_frequency: wp.array(dtype=float),
    drive_amplitude: wp.array(dtype=float),
    drive_phase_lag: wp.array(dtype=float),
    # control in (out when driven: the drive's rest lengths of the last substep)
    muscle_rest_length: wp.array2d(dtype=float),
    # state in
    plate_q_in: wp.array2d(dtype=wp.transform),
    plate_v_in: wp.array2d(dtype=wp.vec3),
    plate_w_in: wp.array2d(dtype=wp.vec3),
    # state out
    plate_q_out: wp.array2d(dtype=wp.transform),
    plate_v_out: wp.array2d(dtype=wp.vec3),
    plate_w_out: wp.array2d(dtype=wp.vec3),
):
    block_id, lane = wp.tid()
    lanes = wp.block_dim()
    fish_count = plate_q_in.shape[0]
    n_plates = m.plate_mass.shape[0]
    n_muscles = m.muscle_plate_a.shape[0]
    n_joints = m.joint_type.shape[0]
    fish0 = block_id * FISH_PER_BLOCK

    plate = wp.tile_zeros(shape=SLOTS, dtype=PlateState, storage="shared")
    load = wp.tile_zeros(shape=SLOTS, dtype=wp.spatial_vector, storage="shared")
    inv_I = wp.tile_zeros(shape=SLOTS, dtype=wp.mat33, storage="shared")

    plate_items = FISH_PER_BLOCK * n_plates
    plate_rounds = (plate_items + lanes - 1) // lanes
    half = (n_joints + 1) // 2  # even joints per fish (the odd ones: n_joints - half)
    joint_rounds = (FISH_PER_BLOCK * half + lanes - 1) // lanes
    step0 = wp.int32(0)
    if drive_waveform >= 0:
        step0 = drive_step[0]

    for r in range(plate_rounds):  # load the plates
        f, i, active, slot = plate_item(r, lanes, lane, n_plates, fish0, fish_count)
        fish = fish0 + f
        S = PlateState()
        if active:
            X = plate_q_in[fish, i]
            S = pack_plate(
                wp.transform_get_translation(X), wp.transform_get_rotation(X), plate_v_in[fish, i], plate_w_in[fish, i]
            )
        wp.tile_scatter_masked(plate, slot, S, active)

    inv_dt = 1.0 / dt
    for s in range(substeps):
        time = float(step0 + s) * dt
        for r in range(plate_rounds):  # loads
            f, i, active, slot = plate_item(r, lanes, lane, n_plates, fish0, fish_count)
            fish = fish0 + f
            base = f * PLATE_CAPACITY
            fi = wp.vec3(0.0)
            ti = wp.vec3(0.0)
            if active:
                fi, ti = plate_weight(m, i, plate_q(plate[slot]))
                for mu in range(n_muscles):
                    a = m.muscle_plate_a[mu]
                    b = m.muscle_plate_b[mu]
                    if a == i or b == i:
                        rest = rest_length_of(
                            fish,
                            mu,
                            time,
                            m,
                            drive_waveform,
                            drive_frequency,
                            drive_amplitude,
                            drive_phase_lag,
                            muscle_rest_length,
                        )
                        Sa = plate[base + a]
                        Sb = plate[base + b]
                        fa, ra, rb = muscle_load(
                            m, mu, rest, plate_x(Sa), plate_q(Sa), plate_v(Sa), plate_w(Sa), plate_x(Sb), plate_q(Sb),
                            plate_v(Sb), plate_w(Sb),
                        )  # fmt: skip
                        if a == i:
                            fi = fi + fa
                            ti = ti + wp.cross(ra, fa)
                        if b == i:
                            fi = fi - fa
                            ti = ti - wp.cross(rb, fa)
                for j in range(n_joints):
                    par = m.joint_parent[j]
                    chi = m.joint_child[j]
                    if m.joint_type[j] == JOINT_HINGE and (par == i or chi == i):
                        Sp = plate[base + par]
                        Sc = plate[base + chi]
                        tau = hinge_torque(
                            plate_q(Sp),
                            plate_q(Sc),
                            plate_w(Sp),
                            plate_w(Sc),
                            m.joint_rel_rest[j],
                            m.joint_axis_child[j],
                            m.joint_stiffness[j],
                            m.joint_damping[j],
                        )
                        if chi == i:
                            ti = ti + tau
                        if par == i:
                            ti = ti - tau
            wp.tile_scatter_masked(load, slot, wp.spatial_vector(fi, ti), active)

        for r in range(plate_rounds):  # predict
            f, i, active, slot = plate_item(r, lanes, lane, n_plates, fish0, fish_count)
            S = PlateState()
            W = wp.mat33()
            if active:
                Si = plate[slot]
                Li = load[slot]
                fi = wp.spatial_top(Li)
                ti = wp.spatial_bottom(Li)
                xi, qi, vi, wi = predict_plate(i, m, dt, fi, ti, plate_x(Si), plate_q(Si), plate_v(Si), plate_w(Si))
                S = pack_plate(xi, qi, vi, wi)
                W = world_inv_inertia(qi, m.plate_inv_inertia[i])
            wp.tile_scatter_masked(plate, slot, S, active)
            wp.tile_scatter_masked(inv_I, slot, W, active)

        for _it in range(iterations):  # joint passes, red-black
            for colour in range(2):
                per_fish = half - colour * (2 * half - n_joints)  # even: half, odd: n_joints - half
                for r in range(joint_rounds):
                    item = r * lanes + lane
                    f = item // wp.max(per_fish, 1)
                    k = item - f * per_fish
                    active = per_fish > 0 and item < FISH_PER_BLOCK * per_fish and fish0 + f < fish_count
                    sp = wp.int32(0)
                    sc = wp.int32(0)
                    Sp = PlateState()
                    Sc = PlateState()
                    if active:
                        j = 2 * k + colour
                        sp = f * PLATE_CAPACITY + m.joint_parent[j]
                        sc = f * PLATE_CAPACITY + m.joint_child[j]
                        Sp = plate[sp]
                        Sc = plate[sc]
                        xp, qp, xc, qc, dvp, dvc, dwp, dwc = project_joint(
                            m, j, inv_dt, plate_x(Sp), plate_q(Sp), plate_x(Sc), plate_q(Sc), inv_I[sp], inv_I[sc]
                        )
                        Sp = pack_plate(xp, qp, plate_v(Sp) + dvp, plate_w(Sp) + dwp)
                        Sc = pack_plate(xc, qc, plate_v(Sc) + dvc, plate_w(Sc) + dwc)
                    wp.tile_scatter_masked(plate, sp, Sp, active)
                    wp.tile_scatter_masked(plate, sc, Sc, active)

        for r in range(plate_rounds):  # renormalise the orientations (as :func:`.joints.project_joints` does)
            f, i, active, slot = plate_item(r, lanes, lane, n_plates, fish0, fish_count)
            S = PlateState()
            if active:
                Si = plate[slot]
                S = pack_plate(plate_x(Si), wp.normalize(plate_q(Si)), plate_v(Si), plate_w(Si))
            wp.tile_scatter_masked(plate, slot, S, active)

    for r in range(plate_rounds):  # write the plates back
        f, i, active, slot = plate_item(r, lanes, lane, n_plates, fish0, fish_count)
        fish = fish0 + f
        if active:
            S = plate[slot]
            plate_q_out[fish, i] = wp.transform(plate_x(S), plate_q(S))
            plate_v_out[fish, i] = plate_v(S)
            plate_w_out[fish, i] = plate_w(S)
    if drive_waveform >= 0 and substeps > 0:  # the control shows the rest lengths of the last substep
        time = float(step0 + substeps - 1) * dt
        muscle_items = FISH_PER_BLOCK * n_muscles
        for r in range((muscle_items + lanes - 1) // lanes):
            item = r * lanes + lane
            f = item // n_muscles
            mu = item - f * n_muscles
            fish = fish0 + f
            if item < muscle_items and fish < fish_count:
                muscle_rest_length[fish, mu] = rest_length_of(
                    fish,
                    mu,
                    time,
                    m,
                    drive_waveform,
                    drive_frequency,
                    drive_amplitude,
                    drive_phase_lag,
                    muscle_rest_length,
                )
