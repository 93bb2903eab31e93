"""``simulate_fish``: ``substeps`` substeps of every fish in one launch (threads ``fish_id``).

Positions are relative to each fish's own origin (``origin_*``, float64, world), which moves
to the fish's first plate whenever that is ``RECENTRE`` away (float32 then resolves 0.1 um
over the whole fish, wherever it swims).

One thread owns one fish: it loads the fish's plates into fixed-size local arrays
(``PLATE_CAPACITY``), runs the whole substep loop on them and writes them back once, so that
nothing goes through global memory between substeps and a control period (or any block of
substeps) is one launch. ``plate_*_in`` may be the same arrays as ``plate_*_out``.

A substep of length ``dt``:

1. muscle rest lengths: from ``muscle_rest_length`` (the brain's control, held over the
   launch), or, when the drive is on (``drive.waveform`` not ``Waveform.NONE``), from the
   open-loop drive at time ``(drive.step[0] + s) dt`` (:func:`.drive.drive_rest_length`);
2. explicit loads from the poses at the start of the substep (:func:`.integrate.accumulate_loads`),
   and in tanks the contacts (:mod:`.tank`): walls and obstacles (:func:`.tank.world_loads`),
   and the tank mates (:func:`.tank.fish_loads`), whose poses at the substep's start come from
   the ``*_in`` arrays (the caller then runs one substep a launch) or, in the variant of
   :func:`tank_block_kernel`, from the thread block's shared memory, whole tanks a block, a
   barrier between substeps (any number of substeps a launch);
3. velocity update, implicit water drag and the predicted pose of every plate
   (:func:`.integrate.predict_plate`);
4. ``iterations`` Newton steps of the direct joint solve over the whole loop, with the
   velocity update (:func:`.joints.solve_joints`).
"""

import warp as wp

from .capacity import MUSCLE_CAPACITY, PLATE_CAPACITY
from .drive import Drive, drive_rest_length
from .enums import TankWalls, Waveform
from .fish_model import FishModel
from .integrate import accumulate_loads, predict_plate
from .joints import SymMat, solve_joints
from .rigid import rotation_matrix
from .tank import Tank, fish_bound, fish_loads, world_loads

SLP_DEPTH_LIMIT = "-mllvm=-slp-recursion-max-depth=4"
"""The flag of Warp 1.19's default ``wp.config.cpu_compiler_flags`` that this module drops."""

# CPU build flags of this module: Warp's configured flags (its default, or the user's) less
# SLP_DEPTH_LIMIT, so that LLVM's SLP vectoriser takes its default depth over the joint solve's
# 3 x 3 blocks: 5.8 % more fish-substeps/s on the CPU, the same bits and the same compile time
# (benchmarks/NOTES.md). None (Warp's host detection alone) stays None. Ignored on CUDA.
CPU_COMPILER_FLAGS = wp.config.cpu_compiler_flags
if CPU_COMPILER_FLAGS:
    CPU_COMPILER_FLAGS = " ".join(f for f in CPU_COMPILER_FLAGS.split() if f != SLP_DEPTH_LIMIT)
wp.set_module_options({"enable_backward": False, "cpu_compiler_flags": CPU_COMPILER_FLAGS})

RECENTRE = wp.constant(1.0)
"""m: how far the first plate may move from its fish's origin before the origin follows."""


def _simulate_kernel(block: int, module: str | None = None) -> wp.Kernel:
    """The substep kernel; ``block`` 0: fish contact read from the ``*_in`` arrays (so one
    substep a launch when tank mates touch); ``block`` > 0: launched with ``block`` threads a
    block holding whole tanks, each substep's poses shared through the block's shared memory
    (tiles), a barrier between substeps, any number of substeps a launch."""
    BLOCK = block

    def simulate_fish(
        # model in
        m: FishModel,
        # solver
        dt: float,
        substeps: int,
        iterations: int,
        # drive in (waveform Waveform.NONE: no drive, rest lengths from the control); the first
        # substep's time is (drive.step[0] + substep0) dt
        drive: Drive,
        substep0: int,
        # tanks in (contact; Tank.fish 1 and no walls or obstacles: none)
        tank: Tank,
        # control in (out when driven: the drive's rest lengths of the last substep)
        muscle_rest_length: wp.array2d(dtype=float),
        # state in
        origin_in: wp.array(dtype=wp.vec3d),
        plate_q_in: wp.array2d(dtype=wp.transform),
        plate_v_in: wp.array2d(dtype=wp.vec3),
        plate_w_in: wp.array2d(dtype=wp.vec3),
        # state out
        origin_out: wp.array(dtype=wp.vec3d),
        plate_q_out: wp.array2d(dtype=wp.transform),
        plate_v_out: wp.array2d(dtype=wp.vec3),
        plate_w_out: wp.array2d(dtype=wp.vec3),
        # contact record out: the deepest overlap (m) and 1 if another fish was touched, kept as the
        # most since the caller last cleared them
        contact_depth: wp.array(dtype=float),
        fish_contact: wp.array(dtype=int),
    ):
        fish_id = wp.tid()
        x = wp.zeros(shape=PLATE_CAPACITY, dtype=wp.vec3)
        q = wp.zeros(shape=PLATE_CAPACITY, dtype=wp.quat)
        # rotation matrices at the substep's start (the joint solve then overwrites them with the predicted poses')
        rot = wp.zeros(shape=PLATE_CAPACITY, dtype=wp.mat33)
        # work space of the joint solve (kernels/joints.py), one per fish for the whole launch
        W_in = wp.zeros(shape=PLATE_CAPACITY, dtype=wp.vec4)
        lever = wp.zeros(shape=PLATE_CAPACITY, dtype=wp.vec4)
        M_out = wp.zeros(shape=PLATE_CAPACITY, dtype=wp.vec4)
        tau = wp.zeros(shape=PLATE_CAPACITY, dtype=wp.vec2)
        Dinv_in = wp.zeros(shape=PLATE_CAPACITY, dtype=SymMat)
        B_in = wp.zeros(shape=PLATE_CAPACITY, dtype=wp.mat33)
        F = wp.zeros(shape=PLATE_CAPACITY, dtype=wp.mat33)
        v = wp.zeros(shape=PLATE_CAPACITY, dtype=wp.vec3)
        w = wp.zeros(shape=PLATE_CAPACITY, dtype=wp.vec3)
        # the loads (N, N m), dead once the plates are predicted: then the joint solve's lam_in and
        # t_out, which it writes before it reads (one array pair fewer in each thread's frame)
        force = wp.zeros(shape=PLATE_CAPACITY, dtype=wp.vec3)
        torque = wp.zeros(shape=PLATE_CAPACITY, dtype=wp.vec3)
        rest = wp.zeros(shape=MUSCLE_CAPACITY, dtype=float)
        n_plates = m.plate_mass.shape[0]
        n_muscles = m.muscle_plate_a.shape[0]
        for i in range(n_plates):
            X = plate_q_in[fish_id, i]
            x[i] = wp.transform_get_translation(X)
            q[i] = wp.transform_get_rotation(X)
            v[i] = plate_v_in[fish_id, i]
            w[i] = plate_w_in[fish_id, i]
        origin = origin_in[fish_id]
        step0 = 0
        if drive.waveform == Waveform.NONE:
            for mu in range(n_muscles):
                rest[mu] = muscle_rest_length[fish_id, mu]
        else:
            step0 = drive.step[0] + substep0
        tank_id = fish_id / tank.fish
        has_world = tank.walls != TankWalls.NONE or tank.cylinders.shape[1] > 0 or tank.spheres.shape[1] > 0
        has_fish = tank.fish > 1 and tank.fish_contact != 0
        deepest = wp.float32(0.0)
        touched = wp.int32(0)
        if wp.static(BLOCK > 0):
            # the block's fish at each substep's start, shared: poses, velocities, origins,
            # bounding spheres; every write of one is a barrier of the block (Warp's tile
            # element assignment), and the gate's write one before them
            lane = fish_id % BLOCK
            base = fish_id - lane
            shared_q = wp.tile_zeros(shape=(BLOCK, PLATE_CAPACITY), dtype=wp.transform, storage="shared")
            shared_v = wp.tile_zeros(shape=(BLOCK, PLATE_CAPACITY), dtype=wp.vec3, storage="shared")
            shared_w = wp.tile_zeros(shape=(BLOCK, PLATE_CAPACITY), dtype=wp.vec3, storage="shared")
            shared_origin = wp.tile_zeros(shape=(BLOCK,), dtype=wp.vec3d, storage="shared")
            shared_bound = wp.tile_zeros(shape=(BLOCK,), dtype=wp.vec4, storage="shared")
            gate = wp.tile_zeros(shape=(BLOCK,), dtype=int, storage="shared")

        for s in range(substeps):
            if drive.waveform != Waveform.NONE:
                time = float(step0 + s) * dt
                for mu in range(n_muscles):
                    rest[mu] = drive_rest_length(
                        drive, fish_id, time, m.muscle_pair[mu], m.muscle_sign[mu], m.muscle_natural_length[mu]
                    )
            for i in range(n_plates):  # one matrix per plate for the loads, the predict step and the solve
                rot[i] = rotation_matrix(q[i])
            accumulate_loads(m, rest, x, q, rot, v, w, force, torque)
            if has_world:
                offset = wp.vec3(origin - tank.centre)
                deepest = wp.max(deepest, world_loads(m, tank, tank_id, offset, x, rot, v, w, force, torque))
            if has_fish:
                d = wp.float32(0.0)
                if wp.static(BLOCK > 0):
                    gate[lane] = s  # every lane has read the last substep's poses
                    for i in range(n_plates):
                        shared_q[lane, i] = wp.transform(x[i], q[i])
                        shared_v[lane, i] = v[i]
                        shared_w[lane, i] = w[i]
                    shared_origin[lane] = origin
                    shared_bound[lane] = fish_bound(m, x)
                    d = fish_loads(m, tank, fish_id, base, shared_q, shared_v, shared_w, shared_origin,
                                   shared_bound, x, force, torque)  # fmt: skip
                else:
                    # from the *_in arrays: the caller runs one substep a launch
                    d = fish_loads(m, tank, fish_id, 0, plate_q_in, plate_v_in, plate_w_in, origin_in, tank.bound,
                                   x, force, torque)  # fmt: skip
                if d > 0.0:
                    touched = 1
                    deepest = wp.max(deepest, d)
            for i in range(n_plates):
                xi, qi, vi, wi = predict_plate(i, m, dt, force[i], torque[i], x[i], q[i], rot[i], v[i], w[i])
                x[i] = xi
                q[i] = qi
                v[i] = vi
                w[i] = wi
            solve_joints(m, iterations, dt, x, q, v, w, rot, W_in, lever, M_out, tau, Dinv_in, B_in, F, force, torque)
            # the fish's own frame follows it: once its first plate is RECENTRE from the origin,
            # the origin (float64) moves there and the positions with it. Decided on the relative
            # state alone, at a substep, so no result depends on where the fish is or on how the
            # substeps are split into launches.
            if wp.dot(x[0], x[0]) > RECENTRE * RECENTRE:
                c = x[0]
                origin = origin + wp.vec3d(c)
                for i in range(n_plates):
                    x[i] = x[i] - c

        origin_out[fish_id] = origin
        for i in range(n_plates):
            plate_q_out[fish_id, i] = wp.transform(x[i], q[i])
            plate_v_out[fish_id, i] = v[i]
            plate_w_out[fish_id, i] = w[i]
        if drive.waveform != Waveform.NONE:  # the control shows the rest lengths of the last substep
            for mu in range(n_muscles):
                muscle_rest_length[fish_id, mu] = rest[mu]
        if has_world or has_fish:
            contact_depth[fish_id] = wp.max(contact_depth[fish_id], deepest)
            fish_contact[fish_id] = wp.max(fish_contact[fish_id], touched)

    return wp.kernel(simulate_fish, enable_backward=False, module=module or "unique")


simulate_fish = _simulate_kernel(0, __name__)
"""The fused substep kernel (see the module docstring; threads ``fish_id``)."""


@wp.kernel
def fish_bounds(
    m: FishModel,
    plate_q: wp.array2d(dtype=wp.transform),
    # out
    bound: wp.array(dtype=wp.vec4),
):
    """Each fish's bounding sphere (threads ``fish_id``; :func:`.tank.fish_bound`)."""
    fish_id = wp.tid()
    x = wp.zeros(shape=PLATE_CAPACITY, dtype=wp.vec3)
    for i in range(m.plate_mass.shape[0]):
        x[i] = wp.transform_get_translation(plate_q[fish_id, i])
    bound[fish_id] = fish_bound(m, x)


_REGISTER_VARIANTS: dict[int, wp.Kernel] = {}


def simulate_fish_kernel(max_registers: int | None = None) -> wp.Kernel:
    """:func:`simulate_fish`, or (``max_registers``: registers per thread, CUDA only) its
    variant built with that ``__maxnreg__`` bound: the same code and arithmetic (ptxas keeps
    what does not fit in local memory; its SASS has the same FFMA / FMUL / FADD, so the same
    multiplies and adds are fused; the bits are checked on CUDA by ``tests/test_body.py``), a
    module of its own, compiled on first use and kept. ``None``: the kernel itself, with as
    many registers as ptxas chooses (``benchmarks/flops.py --ptx`` prints how many)."""
    if max_registers is None:
        return simulate_fish
    if max_registers not in _REGISTER_VARIANTS:
        _REGISTER_VARIANTS[max_registers] = wp.kernel(
            simulate_fish.func, enable_backward=False, cuda_max_registers=max_registers, module="unique"
        )
    return _REGISTER_VARIANTS[max_registers]


_BLOCK_VARIANTS: dict[int, wp.Kernel] = {}


def tank_block_kernel(block: int) -> wp.Kernel:
    """:func:`simulate_fish` for a launch of ``block`` threads a block, each block holding whole
    tanks: the tank mates' poses at each substep's start go through the block's shared memory
    (``block`` x ``PLATE_CAPACITY`` poses, velocities and angular velocities, ~0.9 KB a fish),
    so any number of substeps is one launch. The same arithmetic as one launch a substep (the
    same bits, ``tests/test_tank.py``); a module of its own per ``block``, compiled on first use.
    On the CPU the block's threads are Warp's cooperative fibers (``wp.config.enable_cpu_blocks``)."""
    # blocks of several threads on the CPU too (Warp's cooperative fibers; a launch of block_dim
    # 1, every other launch of warpfish, is unchanged by it)
    wp.config.enable_cpu_blocks = True
    if block not in _BLOCK_VARIANTS:
        _BLOCK_VARIANTS[block] = _simulate_kernel(block)
    return _BLOCK_VARIANTS[block]
