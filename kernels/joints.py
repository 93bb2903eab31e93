"""The joints of one fish, solved directly: Newton steps on the whole closed loop at once.

The fish is one closed loop of plates (two fixed joints, ten hinges) whose hinge axes are all
parallel (:mod:`warpfish.joint_loop` checks). Every substep, after the predict step, the
plates' poses are brought back onto the joints by Newton steps on the constraint equations
``C(x) = 0``: with ``J`` the constraint Jacobian and ``W`` the plates' inverse mass,
``(J W J^T) lam = -C`` and every plate moves by ``W J^T lam``, the mass-weighted smallest
correction that closes the linearised joints (as XPBD's projection, Mueller et al. 2020, but
of all joints at once instead of one after another). The velocities are corrected by the
same displacement / dt (the XPBD velocity update).

Why direct: Gauss-Seidel passes over the loop converge slowly (each joint's correction is
undone in part by its neighbours'; eight passes at dt 0.5 ms left the joints 10-20 um open).
One Newton step of the whole system leaves an error of second order in the predict step's
drift (0.7 um measured), and costs less than eight passes. The eight passes also lost 37 % of
an undamped fish's energy in 1 s; that came from the direction of the projection, not from
the unconverged passes (see :func:`joint_levers`, ``benchmarks/NOTES.md``).

Structure: with parallel hinge axes ``n``, motion splits into the in-plane part (translation
along ``e1``, ``e2`` perpendicular to ``n``, rotation about ``n``) and the out-of-plane part
(translation along ``n``, rotation about ``e1``, ``e2``); the joints' in-plane rows (anchors
together across ``n``; for a fixed joint also the angle about ``n``) involve in-plane motion
only, their out-of-plane rows (anchors together along ``n``, axes aligned) out-of-plane motion
only (exactly for plates whose inertia has ``n`` as a principal axis and whose anchors lie at
the centre of mass's height along ``n``; the Newton steps converge either way). Both systems
are block tridiagonal over the loop, 3 x 3 blocks (a hinge's in-plane block is padded with a
unit row). In-plane the loop closes: the last joint couples to the first, a cyclic system,
solved by block elimination along the chain with the last block as a border (its Schur
complement). Out of plane the loop's closing joint is redundant (the other joints already make
every plate's axis the same and put the anchors at one height) and is left out: a plain block
tridiagonal system. Each step is O(plates) with no iteration inside it.
"""

import warp as wp

from .fish_model import JOINT_FIXED, FishModel
from .integrate import PlateQuat, PlateVec
from .rigid import rotation_matrix, turn_by_impulse

wp.set_module_options({"enable_backward": False})

# work space of the solve: the kernel's fixed-size local arrays, taken by reference (see .integrate)
LoopMat = wp.array(dtype=wp.mat33)
LoopVec = wp.array(dtype=wp.vec3)
LoopLever = wp.array(dtype=wp.vec4)

PLANE_IN = wp.constant(0)  # the in-plane rows / motion (cyclic system)
PLANE_OUT = wp.constant(1)  # the out-of-plane rows / motion (the chain without the closing joint)


@wp.func
def rotation_error(qa: wp.quat, qb: wp.quat, joint_type: int, rel_rest: wp.quat, axis_a: wp.vec3, axis_b: wp.vec3):
    """World rotation vector (rad) by which plate ``b`` is off its constrained orientation
    relative to plate ``a``: for a hinge, ``n_a x n_b`` (the axes' misalignment; its component
    along the axis is zero); for a fixed joint, the rotation from ``q_a rel_rest`` to ``q_b``."""
    if joint_type != JOINT_FIXED:
        return wp.cross(wp.quat_rotate(qa, axis_a), wp.quat_rotate(qb, axis_b))
    qe = qb * wp.quat_inverse(qa * rel_rest)
    dphi = wp.vec3(qe[0], qe[1], qe[2]) * 2.0
    if qe[3] < 0.0:
        dphi = -dphi
    return dphi


@wp.func
def plane_basis(m: FishModel, q: PlateQuat):
    """The loop's hinge axis ``n`` (world, the plates' axes averaged) and two unit vectors
    ``e1``, ``e2`` spanning the plane across it (``e1`` along the first loop plate's
    ``m.loop_reference``, the axis of its frame least aligned with ``n``: its length for the
    paper's fish)."""
    s = wp.vec3(0.0)
    for i in range(m.plate_axis.shape[0]):
        s += wp.quat_rotate(q[i], m.plate_axis[i])
    n = wp.normalize(s)
    x0 = wp.quat_rotate(q[m.loop_plate[0]], m.loop_reference)
    e1 = wp.normalize(x0 - n * wp.dot(x0, n))
    return n, e1, wp.cross(n, e1)


@wp.func
def plate_plane_terms(q: wp.quat, inv_m: wp.vec3, inv_I: wp.mat33, n: wp.vec3, e1: wp.vec3, e2: wp.vec3):
    """What the solve needs of one plate (orientation ``q``; ``inv_m`` its inverse mass along
    the plate axes, ``inv_I`` its inverse inertia in the plate frame), taken in the plate's own
    frame, where its mass is constant: the plane basis there, ``n_l, e1_l, e2_l = R^T (n, e1,
    e2)``, gives

    - ``W_in``, ``W_out``: the inverse mass restricted to each plane's three coordinates,
      in-plane (translation along e1, e2, rotation about n) and out-of-plane (translation along
      n, rotation about e1, e2); the couplings between the planes (zero for a plate whose
      inertia has n as a principal axis) are left to the Newton steps;
    - ``e1_l``, ``e2_l``, from which :func:`joint_levers` takes the lever terms of the plate's
      joint anchors.

    One rotation matrix and three products in place of the world inverse inertia ``R I^-1 R^T``
    and a rotation per lever (``benchmarks/flops_cpu.py``)."""
    rt = wp.transpose(rotation_matrix(q))
    n_l = rt @ n
    e1_l = rt @ e1
    e2_l = rt @ e2
    m1 = wp.cw_mul(inv_m, e1_l)
    i1 = inv_I @ e1_l
    a12 = wp.dot(e2_l, m1)
    b12 = wp.dot(e2_l, i1)
    W_in = wp.mat33(
        wp.dot(e1_l, m1), a12, 0.0,
        a12, wp.dot(e2_l, wp.cw_mul(inv_m, e2_l)), 0.0,
        0.0, 0.0, wp.dot(n_l, inv_I @ n_l),
    )  # fmt: skip
    W_out = wp.mat33(
        wp.dot(n_l, wp.cw_mul(inv_m, n_l)), 0.0, 0.0,
        0.0, wp.dot(e1_l, i1), b12,
        0.0, b12, wp.dot(e2_l, inv_I @ e2_l),
    )  # fmt: skip
    return W_in, W_out, e1_l, e2_l


@wp.func
def joint_levers(anchor: wp.vec3, e1_l: wp.vec3, e2_l: wp.vec3) -> wp.vec2:
    """The two in-plane lever terms ``(n x r).e1, (n x r).e2`` of a joint anchor ``anchor``
    (plate frame) on a plate whose frame holds the plane basis as ``e1_l``, ``e2_l``
    (:func:`plate_plane_terms`), ``r = R anchor`` the anchor's world lever from the plate's
    centre of mass: with ``e2 = n x e1``, ``(n x r).e1 = -r.e2 = -anchor.e2_l`` and
    ``(n x r).e2 = r.e1 = anchor.e1_l``, two products in place of a rotation and a cross
    product. Out of plane they are ``(r x n).e1, ...``, the same terms negated.

    A loop joint ``k``'s Jacobians (:func:`plane_mul`) take ``lever[k] = (plate a's two, plate
    b's two)``, at the orientations ``q0`` of the substep's start, not at the predicted ones:
    the corrections then act along the constraint gradients of the start of the step, as in
    SHAKE (Ryckaert et al. 1977), which keeps the scheme free of the energy loss of a projection
    along the end-of-step gradients (37 % of an undamped fish's energy in 1 s at dt 0.5 ms,
    against < 1 % so, ``tests/test_accuracy.py``). Computed once per substep: the Newton steps
    of both planes share them."""
    return wp.vec2(-wp.dot(anchor, e2_l), wp.dot(anchor, e1_l))


@wp.func
def plane_sign(plane: int) -> float:
    """The sign of the lever terms in ``plane``: the out-of-plane ones are the in-plane ones
    (:func:`joint_levers`) negated."""
    if plane == PLANE_OUT:
        return -1.0
    return 1.0


@wp.func
def row_mask(m: FishModel, k: int, plane: int) -> float:
    """1 if loop joint ``k`` uses the third row of ``plane`` (a fixed joint's in-plane angle,
    every joint's out-of-plane tilt), else 0 (a hinge's free in-plane rotation)."""
    if plane == PLANE_IN and m.loop_joint_type[k] != JOINT_FIXED:
        return 0.0
    return 1.0


@wp.func
def plane_mul(plane: int, c0: float, c1: float, s: float, A: wp.mat33) -> wp.mat33:
    """``M A`` for one plate's side ``M`` of a loop joint's Jacobian in one plane (``Ja = -M``
    with plate ``a``'s lever terms ``c0, c1`` = ``c[0], c[1]``, ``Jb = M`` with plate ``b``'s,
    ``c[2], c[3]``; :func:`joint_levers`), applied as row operations (``M`` is the identity
    but for the levers):

    - in-plane ``M = [[1, 0, c0], [0, 1, c1], [0, 0, s]]``: the anchor gap along e1 and e2
      (translation plus the lever's turn about n) and, with the row mask ``s`` = 1
      (:func:`row_mask`), a fixed joint's rotation error about n;
    - out-of-plane ``M = [[1, c0, c1], [0, 1, 0], [0, 0, 1]]``: the gap along n and the
      rotation error along e1, e2.

    Written out because a general 3 x 3 product costs 27 multiplications where these cost 6-9."""
    r0 = wp.vec3(A[0, 0], A[0, 1], A[0, 2])
    r1 = wp.vec3(A[1, 0], A[1, 1], A[1, 2])
    r2 = wp.vec3(A[2, 0], A[2, 1], A[2, 2])
    if plane == PLANE_IN:
        a = r0 + r2 * c0
        b = r1 + r2 * c1
        c = r2 * s
        return wp.mat33(a[0], a[1], a[2], b[0], b[1], b[2], c[0], c[1], c[2])
    a = r0 + r1 * c0 + r2 * c1
    return wp.mat33(a[0], a[1], a[2], r1[0], r1[1], r1[2], r2[0], r2[1], r2[2])


@wp.func
def plane_sandwich(plane: int, a0: float, a1: float, sa: float, W: wp.mat33, b0: float, b1: float, sb: float):
    """``Ma W Mb^T`` for a symmetric ``W`` (a plate's inverse mass in one plane), ``Ma``,
    ``Mb`` Jacobian sides (:func:`plane_mul`) with lever terms ``a0, a1`` / ``b0, b1`` and row
    masks ``sa`` / ``sb``: ``Ma (Mb W)^T``."""
    return plane_mul(plane, a0, a1, sa, wp.transpose(plane_mul(plane, b0, b1, sb, W)))


@wp.func
def plane_mul_t(plane: int, c0: float, c1: float, s: float, lam: wp.vec3) -> wp.vec3:
    """``M^T lam`` (:func:`plane_mul`): a joint's multipliers as one plate's generalised
    impulse in the plane's coordinates."""
    if plane == PLANE_IN:
        return wp.vec3(lam[0], lam[1], c0 * lam[0] + c1 * lam[1] + s * lam[2])
    return wp.vec3(lam[0], c0 * lam[0] + lam[1], c1 * lam[0] + lam[2])


@wp.func
def sym_minus_product(D: wp.mat33, G: wp.mat33, B: wp.mat33) -> wp.mat33:
    """``D - G B`` for a symmetric ``D`` where ``G B`` is symmetric too (a Schur complement,
    ``G = B^T D_prev^-1``): the upper triangle, mirrored (18 multiplications, not 27)."""
    c0 = wp.vec3(B[0, 0], B[1, 0], B[2, 0])
    c1 = wp.vec3(B[0, 1], B[1, 1], B[2, 1])
    c2 = wp.vec3(B[0, 2], B[1, 2], B[2, 2])
    g0 = wp.vec3(G[0, 0], G[0, 1], G[0, 2])
    g1 = wp.vec3(G[1, 0], G[1, 1], G[1, 2])
    g2 = wp.vec3(G[2, 0], G[2, 1], G[2, 2])
    d00 = D[0, 0] - wp.dot(g0, c0)
    d01 = D[0, 1] - wp.dot(g0, c1)
    d02 = D[0, 2] - wp.dot(g0, c2)
    d11 = D[1, 1] - wp.dot(g1, c1)
    d12 = D[1, 2] - wp.dot(g1, c2)
    d22 = D[2, 2] - wp.dot(g2, c2)
    return wp.mat33(d00, d01, d02, d01, d11, d12, d02, d12, d22)


@wp.func
def sym_inverse(A: wp.mat33) -> wp.mat33:
    """The inverse of a symmetric ``A`` from its upper triangle: six cofactors, 30 FLOPs where
    ``wp.inverse`` takes 50; zero for a singular ``A``, as ``wp.inverse``."""
    c00 = A[1, 1] * A[2, 2] - A[1, 2] * A[1, 2]
    c01 = A[0, 2] * A[1, 2] - A[0, 1] * A[2, 2]
    c02 = A[0, 1] * A[1, 2] - A[0, 2] * A[1, 1]
    c11 = A[0, 0] * A[2, 2] - A[0, 2] * A[0, 2]
    c12 = A[0, 1] * A[0, 2] - A[0, 0] * A[1, 2]
    c22 = A[0, 0] * A[1, 1] - A[0, 1] * A[0, 1]
    det = A[0, 0] * c00 + A[0, 1] * c01 + A[0, 2] * c02
    if det == 0.0:
        return wp.mat33(0.0)
    r = 1.0 / det
    return wp.mat33(c00 * r, c01 * r, c02 * r, c01 * r, c11 * r, c12 * r, c02 * r, c12 * r, c22 * r)


@wp.func
def joint_row_errors(m: FishModel, k: int, n: wp.vec3, e1: wp.vec3, e2: wp.vec3, x: PlateVec, q: PlateQuat):
    """Loop joint ``k``'s error in the three rows of each plane (m or rad; see
    :func:`plane_mul`) at the current poses ``x``, ``q``: in-plane (the anchor gap along e1,
    e2; a fixed joint's rotation error about n, a hinge's free rotation 0), then out of plane
    (the gap along n; the rotation error along e1, e2)."""
    a = m.loop_plate[k]
    b = m.loop_plate[(k + 1) % m.loop_plate.shape[0]]
    g = (x[b] + wp.quat_rotate(q[b], m.loop_anchor_b[k])) - (x[a] + wp.quat_rotate(q[a], m.loop_anchor_a[k]))
    jt = m.loop_joint_type[k]
    dphi = rotation_error(q[a], q[b], jt, m.loop_rel_rest[k], m.plate_axis[a], m.plate_axis[b])
    angle = 0.0
    if jt == JOINT_FIXED:
        angle = wp.dot(dphi, n)
    return wp.vec3(wp.dot(g, e1), wp.dot(g, e2), angle), wp.vec3(wp.dot(g, n), wp.dot(dphi, e1), wp.dot(dphi, e2))


@wp.func
def row_blocks(m: FishModel, plane: int, k: int, n_rows: int, W: LoopMat, lever: LoopLever):
    """Row ``k`` of one plane's system ``J W J^T`` (:func:`newton_step`): its diagonal block
    ``D[k] = Ma W_k Ma^T + Mb W_k+1 Mb^T`` (a masked row padded with a unit diagonal) and its
    coupling to the next row ``B[k] = Jb[k] W_k+1 Ja[k+1]^T`` (zero for the plane's last row)."""
    n_loop = m.loop_plate.shape[0]
    sign = plane_sign(plane)
    sk = row_mask(m, k, plane)
    ck = lever[k] * sign
    W_next = W[(k + 1) % n_loop]
    D = plane_sandwich(plane, ck[0], ck[1], sk, W[k], ck[0], ck[1], sk)
    D = D + plane_sandwich(plane, ck[2], ck[3], sk, W_next, ck[2], ck[3], sk)
    D = D + wp.diag(wp.vec3(0.0, 0.0, 1.0 - sk))
    Bk = wp.mat33(0.0)
    if k + 1 < n_rows:
        cn = lever[k + 1] * sign
        Bk = -plane_sandwich(plane, ck[2], ck[3], sk, W_next, cn[0], cn[1], row_mask(m, k + 1, plane))
    return D, Bk


@wp.func
def plate_impulse(m: FishModel, plane: int, k: int, n_rows: int, lever: LoopLever, lam: LoopVec) -> wp.vec3:
    """``J^T lam`` on the plate at loop position ``k`` in one plane's coordinates: it is plate
    ``a`` of joint ``k`` (``-Ma^T lam_k``) and plate ``b`` of joint ``k - 1`` (``Mb^T lam_k-1``)."""
    n_loop = m.loop_plate.shape[0]
    sign = plane_sign(plane)
    p = wp.vec3(0.0)
    if k < n_rows:
        ck = lever[k] * sign
        p = -plane_mul_t(plane, ck[0], ck[1], row_mask(m, k, plane), lam[k])
    kp = (k + n_loop - 1) % n_loop
    if kp < n_rows:
        cp = lever[kp] * sign
        p = p + plane_mul_t(plane, cp[2], cp[3], row_mask(m, kp, plane), lam[kp])
    return p


@wp.func
def newton_step(
    m: FishModel,
    inv_dt: float,
    n: wp.vec3,
    e1: wp.vec3,
    e2: wp.vec3,
    x: PlateVec,
    q: PlateQuat,
    v: PlateVec,
    w: PlateVec,
    W_in: LoopMat,
    W_out: LoopMat,
    lever: LoopLever,
    Dinv_in: LoopMat,
    B_in: LoopMat,
    F: LoopMat,
    lam_in: LoopVec,
    Dinv_out: LoopMat,
    B_out: LoopMat,
    lam_out: LoopVec,
):
    """One Newton step of the joint rows of both planes over the whole loop: solve
    ``(J W J^T) lam = -C`` in each plane from the same poses and move every plate by the sum of
    the two planes' ``W J^T lam`` (poses; velocities by that / dt). ``W_in[k]``, ``W_out[k]``
    are the inverse masses of the plate at loop position ``k`` in each plane, ``lever[k]``
    joint ``k``'s in-plane lever terms (:func:`joint_levers`; out of plane they are negated);
    the rest is work space (one fish's, reused every step).

    Joint ``k``'s Jacobian is ``Ja = -Ma`` on plate ``a`` (loop position ``k``) and ``Jb = Mb``
    on plate ``b`` (``k + 1``) (:func:`plane_mul`). ``J W J^T`` is block tridiagonal in each
    plane (:func:`row_blocks`); a loop's in-plane rows also couple its last joint to its first
    (``A[last, 0]``), a cyclic system. Out of plane a loop's closing joint is left out, so both
    planes eliminate the same ``mc`` rows down the chain (``mc`` = the joints less one for a
    loop, the joints for a chain), assembled block by block as the elimination runs, storing
    only what the back substitution needs: ``Dinv`` (the eliminated diagonal block, inverted),
    ``B``, ``lam`` (the eliminated right-hand side, then the multiplier) and, in-plane for a
    loop, ``F[i]`` (row ``i``'s coupling to the last block, which is eliminated as a border:
    its Schur complement ``S`` is solved last).

    The two planes are eliminated side by side, row ``i`` of one beside row ``i`` of the other:
    each row waits on the previous row's inverse, and two independent chains let the processor
    overlap them. Taking both planes from the same poses (rather than the out-of-plane step
    from the poses the in-plane step left) changes the step only through the planes' coupling,
    which is zero for plates whose inertia has n as a principal axis (:mod:`.joints`)."""
    n_loop = m.loop_plate.shape[0]
    n_joints = m.loop_joint_type.shape[0]
    rows_in = n_joints
    rows_out = n_joints
    cyclic = 0
    if n_joints == n_loop:  # a loop: cyclic in-plane, its closing joint left out of plane
        cyclic = 1
        rows_out = n_loop - 1
    mc = rows_in - cyclic
    last = rows_in - 1
    S = wp.mat33(0.0)
    s = wp.vec3(0.0)
    B_last = wp.mat33(0.0)
    if cyclic != 0:  # the border: the last joint, from position `last` to position 0
        S, _B = row_blocks(m, PLANE_IN, last, rows_in, W_in, lever)  # its diagonal block (no next row)
        sl = row_mask(m, last, PLANE_IN)
        cl = lever[last]
        c0 = lever[0]
        err_last_in, _err_last_out = joint_row_errors(m, last, n, e1, e2, x, q)
        s = -err_last_in
        B_last = -plane_sandwich(PLANE_IN, cl[2], cl[3], sl, W_in[0], c0[0], c0[1], row_mask(m, 0, PLANE_IN))
    for i in range(mc):
        err_in, err_out = joint_row_errors(m, i, n, e1, e2, x, q)
        # in-plane row i
        Di, Bi = row_blocks(m, PLANE_IN, i, rows_in, W_in, lever)
        bi = -err_in
        Fi = wp.mat33(0.0)
        if cyclic != 0:
            if i == 0:
                Fi = wp.transpose(B_last)
            if i == mc - 1:
                Fi = Fi + Bi  # row mc-1's coupling to the last block
        # out-of-plane row i
        Do, Bo = row_blocks(m, PLANE_OUT, i, rows_out, W_out, lever)
        bo = -err_out
        if i > 0:
            G = wp.transpose(B_in[i - 1]) @ Dinv_in[i - 1]
            Di = sym_minus_product(Di, G, B_in[i - 1])
            bi = bi - G @ lam_in[i - 1]
            if cyclic != 0:
                Fi = Fi - G @ F[i - 1]
            Go = wp.transpose(B_out[i - 1]) @ Dinv_out[i - 1]
            Do = sym_minus_product(Do, Go, B_out[i - 1])
            bo = bo - Go @ lam_out[i - 1]
        Dinv_in[i] = sym_inverse(Di)
        lam_in[i] = bi
        B_in[i] = Bi
        Dinv_out[i] = sym_inverse(Do)
        lam_out[i] = bo
        B_out[i] = Bo
        if cyclic != 0:
            F[i] = Fi
            H = wp.transpose(Fi) @ Dinv_in[i]
            S = sym_minus_product(S, H, Fi)
            s = s - H @ bi
    lam_last = wp.vec3(0.0)
    if cyclic != 0:
        lam_last = sym_inverse(S) @ s
        lam_in[last] = lam_last
    nxt_in = wp.vec3(0.0)
    nxt_out = wp.vec3(0.0)
    for r in range(mc):
        i = mc - 1 - r
        bi = lam_in[i]
        bo = lam_out[i]
        if i < mc - 1:
            bi = bi - B_in[i] @ nxt_in
            bo = bo - B_out[i] @ nxt_out
        if cyclic != 0:
            bi = bi - F[i] @ lam_last
        nxt_in = Dinv_in[i] @ bi
        nxt_out = Dinv_out[i] @ bo
        lam_in[i] = nxt_in
        lam_out[i] = nxt_out
    # every plate moves by the two planes' W J^T lam, in-plane (e1, e2; about n) and out of
    # plane (along n; about e1, e2)
    for k in range(n_loop):
        d_in = W_in[k] @ plate_impulse(m, PLANE_IN, k, rows_in, lever, lam_in)
        d_out = W_out[k] @ plate_impulse(m, PLANE_OUT, k, rows_out, lever, lam_out)
        dx = e1 * d_in[0] + e2 * d_in[1] + n * d_out[0]
        dth = n * d_in[2] + e1 * d_out[1] + e2 * d_out[2]
        i = m.loop_plate[k]
        x[i] = x[i] + dx
        q[i] = turn_by_impulse(q[i], dth)
        v[i] = v[i] + dx * inv_dt
        w[i] = w[i] + dth * inv_dt


@wp.func
def solve_joints(
    m: FishModel,
    iterations: int,
    dt: float,
    x: PlateVec,
    q: PlateQuat,
    v: PlateVec,
    w: PlateVec,
    q0: PlateQuat,
    W_in: LoopMat,
    W_out: LoopMat,
    lever: LoopLever,
    Dinv_in: LoopMat,
    B_in: LoopMat,
    F: LoopMat,
    lam_in: LoopVec,
    Dinv_out: LoopMat,
    B_out: LoopMat,
    lam_out: LoopVec,
):
    """``iterations`` Newton steps (:func:`newton_step`, both planes at once) that bring the
    predicted poses ``x, q`` of one fish onto its joints, correcting ``v, w`` by the
    displacement / dt; ``q0`` the orientations at the substep's start. The plane basis, the
    plates' inverse masses in it and the joints' lever terms (the Jacobians,
    :func:`joint_levers`) are taken once, at ``q0``, into the work space ``W_in``, ``W_out``,
    ``lever``; the rest is the elimination's. The orientations are renormalised after the
    steps."""
    inv_dt = 1.0 / dt
    if m.loop_joint_type.shape[0] == 0:
        return
    n, e1, e2 = plane_basis(m, q0)
    n_loop = m.loop_plate.shape[0]
    # joint k joins the plates at loop positions k (its plate a) and k + 1 (its plate b): its
    # levers are written once both plates' frames are known, the closing joint's after the loop
    first_e1 = wp.vec3(0.0)
    first_e2 = wp.vec3(0.0)
    prev_e1 = wp.vec3(0.0)
    prev_e2 = wp.vec3(0.0)
    for k in range(n_loop):
        i = m.loop_plate[k]
        wi, wo, e1_l, e2_l = plate_plane_terms(q0[i], m.plate_inv_mass[i], m.plate_inv_inertia[i], n, e1, e2)
        W_in[k] = wi
        W_out[k] = wo
        if k == 0:
            first_e1 = e1_l
            first_e2 = e2_l
        else:
            la = joint_levers(m.loop_anchor_a[k - 1], prev_e1, prev_e2)
            lb = joint_levers(m.loop_anchor_b[k - 1], e1_l, e2_l)
            lever[k - 1] = wp.vec4(la[0], la[1], lb[0], lb[1])
        prev_e1 = e1_l
        prev_e2 = e2_l
    if m.loop_joint_type.shape[0] == n_loop:  # a loop: its closing joint, from the last plate to the first
        la = joint_levers(m.loop_anchor_a[n_loop - 1], prev_e1, prev_e2)
        lb = joint_levers(m.loop_anchor_b[n_loop - 1], first_e1, first_e2)
        lever[n_loop - 1] = wp.vec4(la[0], la[1], lb[0], lb[1])
    for _it in range(iterations):
        newton_step(
            m, inv_dt, n, e1, e2, x, q, v, w, W_in, W_out, lever, Dinv_in, B_in, F, lam_in, Dinv_out, B_out, lam_out
        )
    for i in range(m.plate_inv_inertia.shape[0]):
        q[i] = wp.normalize(q[i])
