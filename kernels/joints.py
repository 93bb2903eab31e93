"""The joints of one fish, solved directly: Newton steps on the whole closed loop at once.

The fish is one closed loop of plates (two fixed joints, ten hinges) whose hinge axes are all
parallel (:mod:`warpfish.joint_loop` checks). Every substep, after the predict step, the
plates' poses are brought back onto the joints by Newton steps on the constraint equations
``C(x) = 0``: with ``J`` the constraint Jacobian and ``W`` the plates' inverse mass,
``(J W J^T) lam = -C`` and every plate moves by ``W J^T lam``, the mass-weighted smallest
correction that closes the linearised joints (as XPBD's projection, Mueller et al. 2020, but
of all joints at once instead of one after another). The velocities are corrected by the
same displacement / dt (as XPBD updates its velocities).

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
the centre of mass's height along ``n``; the Newton steps converge either way).

In-plane the system is block tridiagonal over the loop, 3 x 3 blocks (a hinge's in-plane block
is padded with a unit row, whose products the elimination skips: :func:`mul_rows`), and the loop
closes: the last joint couples to the first, a cyclic system, solved by block elimination along
the chain with the last block as a border (its Schur complement).

Out of plane the loop's closing joint is redundant (the other joints already make every
plate's axis the same and put the anchors at one height) and is left out, and what is left is
a chain whose every joint fixes all three of its coordinates: each plate's out-of-plane
correction follows from the previous plate's and the joint's error, so the corrections that
close the chain's joints are an affine function of the first plate's (a rigid out-of-plane
motion of the whole fish plus a particular solution, :func:`chain_step`), and the
mass-weighted smallest of them is a 3 x 3 solve (:func:`newton_step`). In exact arithmetic it
is the same correction as that of the chain's ``(J W J^T) lam = -C`` (the smallest correction
in the same norm among the same set), for about a quarter of the block elimination's arithmetic
(~590 FLOPs a substep against ~2,630, ``benchmarks/NOTES.md``). Each step is O(plates) with no
iteration inside it.
"""

import warp as wp

from .fish_model import JOINT_FIXED, FishModel
from .integrate import PlateMat, PlateQuat, PlateVec
from .rigid import inertia_mul, rotate_axis, rotation_matrix, turn_by_impulse

wp.set_module_options({"enable_backward": False})

SymMat = wp.types.vector(length=6, dtype=wp.float32)
"""A symmetric 3 x 3 held as its upper triangle ``(a00, a01, a02, a11, a12, a22)``
(:func:`sym_pack`, :func:`sym_unpack`)."""

# work space of the solve: the kernel's fixed-size local arrays, taken by reference (see .integrate)
LoopMat = wp.array(dtype=wp.mat33)
LoopSym = wp.array(dtype=SymMat)
LoopVec = wp.array(dtype=wp.vec3)
LoopLever = wp.array(dtype=wp.vec4)
LoopVec2 = wp.array(dtype=wp.vec2)
LoopVec4 = wp.array(dtype=wp.vec4)


@wp.func
def rotation_error(
    qa: wp.quat,
    qb: wp.quat,
    ra: wp.mat33,
    rb: wp.mat33,
    joint_type: int,
    rel_rest: wp.quat,
    axis_a: wp.vec3,
    axis_b: wp.vec3,
    column_a: int,
    column_b: int,
):
    """World rotation vector (rad) by which plate ``b`` is off its constrained orientation
    relative to plate ``a`` (orientations ``qa``, ``qb``; ``ra``, ``rb`` their rotation
    matrices): for a hinge, ``n_a x n_b`` (the axes' misalignment; its component along the axis
    is zero); for a fixed joint, the rotation from ``q_a rel_rest`` to ``q_b``."""
    if joint_type != JOINT_FIXED:
        return wp.cross(rotate_axis(ra, axis_a, column_a), rotate_axis(rb, axis_b, column_b))
    qe = qb * wp.quat_inverse(qa * rel_rest)
    dphi = wp.vec3(qe[0], qe[1], qe[2]) * 2.0
    if qe[3] < 0.0:
        dphi = -dphi
    return dphi


@wp.func
def plane_basis(m: FishModel, rot: PlateMat):
    """The loop's hinge axis ``n`` (world, the plates' axes averaged) and two unit vectors
    ``e1``, ``e2`` spanning the plane across it (``e1`` along the first loop plate's
    ``m.loop_reference``, the axis of its frame least aligned with ``n``: its length for the
    paper's fish), from the plates' rotation matrices ``rot``."""
    s = wp.vec3(0.0)
    for i in range(m.plate_axis.shape[0]):
        s += rotate_axis(rot[i], m.plate_axis[i], m.plate_axis_column[i])
    n = wp.normalize(s)
    x0 = rot[m.loop_plate[0]] @ m.loop_reference
    e1 = wp.normalize(x0 - n * wp.dot(x0, n))
    return n, e1, wp.cross(n, e1)


@wp.func
def plate_plane_terms(
    r: wp.mat33, inv_m: wp.vec3, inv_I: wp.mat33, principal: int, n: wp.vec3, e1: wp.vec3, e2: wp.vec3
):
    """What the solve needs of one plate (rotation matrix ``r``; ``inv_m`` its inverse mass along
    the plate axes, ``inv_I`` its inverse inertia in the plate frame, ``principal`` as in
    :func:`.rigid.inertia_mul`), taken in the plate's own frame, where its mass is constant: the
    plane basis there, ``n_l, e1_l, e2_l = R^T (n, e1, e2)`` (``e2_l = n_l x e1_l``), gives

    - ``W_in``: the inverse mass restricted to the in-plane coordinates (translation along e1,
      e2, rotation about n), ``[[w00, w01, 0], [w01, w11, 0], [0, 0, d]]`` held as ``(w00,
      w01, w11, d)``;
    - ``M_out``: the inverse of the inverse mass restricted to the out-of-plane coordinates
      (translation along n, rotation about e1, e2), ``[[mu, 0, 0], [0, P00, P01], [0, P01,
      P11]]`` held as ``(mu, P00, P01, P11)`` (kg; kg m^2): the norm in which
      :func:`newton_step` takes the smallest out-of-plane correction;
    - ``e1_l``, ``e2_l``, from which :func:`joint_levers` takes the lever terms of the plate's
      joint anchors.

    The couplings between the planes (zero for a plate whose inertia has n as a principal
    axis) are left to the Newton steps. One rotation matrix and three products in place of the
    world inverse inertia ``R I^-1 R^T`` and a rotation per lever; one division for both
    inverses of ``M_out`` (``benchmarks/flops_cpu.py``)."""
    rt = wp.transpose(r)
    n_l = rt @ n
    e1_l = rt @ e1
    e2_l = wp.cross(n_l, e1_l)  # R^T (n x e1) for a rotation R
    m1 = wp.cw_mul(inv_m, e1_l)
    i1 = inertia_mul(inv_I, principal, e1_l)
    W_in = wp.vec4(
        wp.dot(e1_l, m1),
        wp.dot(e2_l, m1),
        wp.dot(e2_l, wp.cw_mul(inv_m, e2_l)),
        wp.dot(n_l, inertia_mul(inv_I, principal, n_l)),
    )
    # the out-of-plane inverse mass [[wn, 0, 0], [0, w11, w12], [0, w12, w22]], inverted with
    # one division: 1 / (wn det) gives both 1 / wn and the 2 x 2 block's 1 / det
    wn = wp.dot(n_l, wp.cw_mul(inv_m, n_l))
    w11 = wp.dot(e1_l, i1)
    w12 = wp.dot(e2_l, i1)
    w22 = wp.dot(e2_l, inertia_mul(inv_I, principal, e2_l))
    det = w11 * w22 - w12 * w12
    rinv = 1.0 / (wn * det)
    rn = wn * rinv
    M_out = wp.vec4(det * rinv, w22 * rn, -w12 * rn, w11 * rn)
    return W_in, M_out, e1_l, e2_l


@wp.func
def joint_levers(anchor: wp.vec3, e1_l: wp.vec3, e2_l: wp.vec3) -> wp.vec2:
    """The two in-plane lever terms ``(n x r).e1, (n x r).e2`` of a joint anchor ``anchor``
    (plate frame) on a plate whose frame holds the plane basis as ``e1_l``, ``e2_l``
    (:func:`plate_plane_terms`), ``r = R anchor`` the anchor's world lever from the plate's
    centre of mass: with ``e2 = n x e1``, ``(n x r).e1 = -r.e2 = -anchor.e2_l`` and
    ``(n x r).e2 = r.e1 = anchor.e1_l``, two products in place of a rotation and a cross
    product. Out of plane they are ``(r x n).e1, ...``, the same terms negated
    (:func:`chain_step`).

    A loop joint ``k``'s Jacobians (:func:`plane_sandwich`, :func:`chain_step`) take ``lever[k] =
    (plate a's two, plate b's two)``, at the orientations of the substep's start, not at
    the predicted ones: the corrections then act along the constraint gradients of the start of
    the step, as in SHAKE (Ryckaert et al. 1977), which keeps the scheme free of the energy loss
    of a projection along the end-of-step gradients (37 % of an undamped fish's energy in 1 s at
    dt 0.5 ms, against < 1 % so, ``tests/test_accuracy.py``). Computed once per substep: the
    Newton steps of both planes share them."""
    return wp.vec2(-wp.dot(anchor, e2_l), wp.dot(anchor, e1_l))


@wp.func
def row_full(m: FishModel, k: int) -> int:
    """1 if loop joint ``k`` uses the third in-plane row (a fixed joint's angle about n), 0 if
    not (a hinge's free in-plane rotation: its block's third row is padding, a unit diagonal
    and zero couplings, :func:`row_blocks`, which the elimination skips, :func:`mul_rows`)."""
    if m.loop_joint_type[k] == JOINT_FIXED:
        return 1
    return 0


@wp.func
def row_mask(m: FishModel, k: int) -> float:
    """:func:`row_full` as the Jacobian's factor on the third row (1.0 or 0.0)."""
    return float(row_full(m, k))


@wp.func
def plane_sandwich(a0: float, a1: float, sa: float, W: wp.vec4, b0: float, b1: float, sb: float):
    """``Ma W Mb^T`` for two sides of loop joints' in-plane Jacobians and one plate's in-plane
    inverse mass ``W = [[w00, w01, 0], [w01, w11, 0], [0, 0, d]]``, held as ``(w00, w01, w11,
    d)`` (:func:`plate_plane_terms`).

    A joint's in-plane Jacobian is ``Ja = -M`` on its plate ``a`` (lever terms ``c[0], c[1]``,
    :func:`joint_levers`) and ``Jb = M`` on its plate ``b`` (``c[2], c[3]``), ``M = [[1, 0,
    c0], [0, 1, c1], [0, 0, s]]``: the anchor gap along e1 and e2 (translation plus the lever's
    turn about n) and, with the row mask ``s`` = 1 (:func:`row_mask`), a fixed joint's rotation
    error about n. Here ``Ma`` has lever terms ``a0, a1`` and mask ``sa``, ``Mb`` ``b0, b1`` and
    ``sb``: with ``u = d (a0, a1, sa)``, ``Ma W Mb^T = [[w00 + u0 b0, w01 + u0 b1, u0 sb], [w01
    + u1 b0, w11 + u1 b1, u1 sb], [u2 b0, u2 b1, u2 sb]]``, 16 FLOPs (as two row operations on a
    general ``W``, 30)."""
    d = W[3]
    u0 = a0 * d
    u1 = a1 * d
    u2 = sa * d
    return wp.mat33(
        W[0] + u0 * b0, W[1] + u0 * b1, u0 * sb,
        W[1] + u1 * b0, W[2] + u1 * b1, u1 * sb,
        u2 * b0, u2 * b1, u2 * sb,
    )  # fmt: skip


@wp.func
def plane_mul_t(c0: float, c1: float, s: float, lam: wp.vec3) -> wp.vec3:
    """``M^T lam`` (:func:`plane_sandwich`): a joint's in-plane multipliers as one plate's
    generalised impulse in the plane's coordinates."""
    return wp.vec3(lam[0], lam[1], c0 * lam[0] + c1 * lam[1] + s * lam[2])


@wp.func
def plane_inv_mass_mul(W: wp.vec4, p: wp.vec3) -> wp.vec3:
    """``W p`` for an in-plane inverse mass ``W = [[a, b, 0], [b, c, 0], [0, 0, d]]`` held as
    ``(a, b, c, d)`` (:func:`plate_plane_terms`): 7 FLOPs of the general product's 15."""
    return wp.vec3(W[0] * p[0] + W[1] * p[1], W[1] * p[0] + W[2] * p[1], W[3] * p[2])


@wp.func
def sym_pack(A: wp.mat33) -> SymMat:
    """The upper triangle of a symmetric ``A`` (:data:`SymMat`)."""
    return SymMat(A[0, 0], A[0, 1], A[0, 2], A[1, 1], A[1, 2], A[2, 2])


@wp.func
def sym_unpack(a: SymMat) -> wp.mat33:
    """The symmetric 3 x 3 whose upper triangle is ``a`` (:func:`sym_pack`)."""
    return wp.mat33(a[0], a[1], a[2], a[1], a[3], a[4], a[2], a[4], a[5])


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
def mul_rows(A: wp.mat33, B: wp.mat33, inner3: int, rows3: int) -> wp.mat33:
    """``A B`` for blocks of the in-plane elimination whose third inner index (``inner3`` = 0:
    ``A``'s third column or ``B``'s third row is zero) or third row (``rows3`` = 0: ``A``'s
    third row is zero) belongs to a hinge's padding (:func:`row_full`): those products are
    skipped (18 FLOPs for a 2 x 2 product, 45 for the full one)."""
    b0 = wp.vec3(B[0, 0], B[0, 1], B[0, 2])
    b1 = wp.vec3(B[1, 0], B[1, 1], B[1, 2])
    r0 = b0 * A[0, 0] + b1 * A[0, 1]
    r1 = b0 * A[1, 0] + b1 * A[1, 1]
    r2 = wp.vec3(0.0)
    if rows3 != 0:
        r2 = b0 * A[2, 0] + b1 * A[2, 1]
    if inner3 != 0:
        b2 = wp.vec3(B[2, 0], B[2, 1], B[2, 2])
        r0 = r0 + b2 * A[0, 2]
        r1 = r1 + b2 * A[1, 2]
        if rows3 != 0:
            r2 = r2 + b2 * A[2, 2]
    return wp.mat33(r0[0], r0[1], r0[2], r1[0], r1[1], r1[2], r2[0], r2[1], r2[2])


@wp.func
def mul_vec_rows(A: wp.mat33, v: wp.vec3, inner3: int, rows3: int) -> wp.vec3:
    """``A v`` with the padding's products skipped as in :func:`mul_rows`."""
    r0 = A[0, 0] * v[0] + A[0, 1] * v[1]
    r1 = A[1, 0] * v[0] + A[1, 1] * v[1]
    r2 = 0.0
    if rows3 != 0:
        r2 = A[2, 0] * v[0] + A[2, 1] * v[1]
    if inner3 != 0:
        r0 = r0 + A[0, 2] * v[2]
        r1 = r1 + A[1, 2] * v[2]
        if rows3 != 0:
            r2 = r2 + A[2, 2] * v[2]
    return wp.vec3(r0, r1, r2)


@wp.func
def dot_rows(a: wp.vec3, b: wp.vec3, inner3: int) -> float:
    """``a . b``, its third term skipped for ``inner3`` = 0 (:func:`mul_rows`)."""
    d = a[0] * b[0] + a[1] * b[1]
    if inner3 != 0:
        d = d + a[2] * b[2]
    return d


@wp.func
def sym_minus_product_rows(D: wp.mat33, G: wp.mat33, B: wp.mat33, inner3: int, out3: int) -> wp.mat33:
    """:func:`sym_minus_product` with the padding skipped: ``inner3`` = 0 drops the third inner
    index, ``out3`` = 0 keeps ``D``'s third row and column (a hinge's padding, which the
    product does not touch)."""
    if inner3 != 0 and out3 != 0:
        return sym_minus_product(D, G, B)
    g0 = wp.vec3(G[0, 0], G[0, 1], G[0, 2])
    g1 = wp.vec3(G[1, 0], G[1, 1], G[1, 2])
    c0 = wp.vec3(B[0, 0], B[1, 0], B[2, 0])
    c1 = wp.vec3(B[0, 1], B[1, 1], B[2, 1])
    d00 = D[0, 0] - dot_rows(g0, c0, inner3)
    d01 = D[0, 1] - dot_rows(g0, c1, inner3)
    d11 = D[1, 1] - dot_rows(g1, c1, inner3)
    d02 = D[0, 2]
    d12 = D[1, 2]
    d22 = D[2, 2]
    if out3 != 0:
        c2 = wp.vec3(B[0, 2], B[1, 2], B[2, 2])
        g2 = wp.vec3(G[2, 0], G[2, 1], G[2, 2])
        d02 = d02 - dot_rows(g0, c2, inner3)
        d12 = d12 - dot_rows(g1, c2, inner3)
        d22 = d22 - dot_rows(g2, c2, inner3)
    return wp.mat33(d00, d01, d02, d01, d11, d12, d02, d12, d22)


@wp.func
def sym_inverse_rows(A: wp.mat33, full: int) -> wp.mat33:
    """:func:`sym_inverse` of an in-plane diagonal block; a hinge's (``full`` = 0: ``[[a, b, 0],
    [b, c, 0], [0, 0, 1]]``) as its 2 x 2 block's inverse and the unit padding."""
    if full != 0:
        return sym_inverse(A)
    det = A[0, 0] * A[1, 1] - A[0, 1] * A[0, 1]
    if det == 0.0:
        return wp.mat33(0.0)
    r = 1.0 / det
    b = -A[0, 1] * r
    return wp.mat33(A[1, 1] * r, b, 0.0, b, A[0, 0] * r, 0.0, 0.0, 0.0, 1.0)


@wp.func
def joint_row_errors(
    m: FishModel, k: int, n: wp.vec3, e1: wp.vec3, e2: wp.vec3, x: PlateVec, q: PlateQuat, rot: PlateMat
):
    """Loop joint ``k``'s error in the three rows of each plane (m or rad; see
    :func:`plane_sandwich`) at the current poses ``x``, ``q`` (``rot`` their rotation
    matrices): in-plane (the anchor gap along e1, e2; a fixed joint's rotation error about n, a
    hinge's free rotation 0), then out of plane (the gap along n; the rotation error along e1,
    e2)."""
    a = m.loop_plate[k]
    b = m.loop_plate[(k + 1) % m.loop_plate.shape[0]]
    ra = rot[a]
    rb = rot[b]
    g = (x[b] + rb @ m.loop_anchor_b[k]) - (x[a] + ra @ m.loop_anchor_a[k])
    jt = m.loop_joint_type[k]
    dphi = rotation_error(
        q[a],
        q[b],
        ra,
        rb,
        jt,
        m.loop_rel_rest[k],
        m.plate_axis[a],
        m.plate_axis[b],
        m.plate_axis_column[a],
        m.plate_axis_column[b],
    )
    angle = 0.0
    if jt == JOINT_FIXED:
        angle = wp.dot(dphi, n)
    return wp.vec3(wp.dot(g, e1), wp.dot(g, e2), angle), wp.vec3(wp.dot(g, n), wp.dot(dphi, e1), wp.dot(dphi, e2))


@wp.func
def row_blocks(m: FishModel, k: int, n_rows: int, W: LoopVec4, lever: LoopLever):
    """Row ``k`` of the in-plane system ``J W J^T`` (:func:`newton_step`): its diagonal block
    ``D[k] = Ma W_k Ma^T + Mb W_k+1 Mb^T`` (a masked row padded with a unit diagonal) and its
    coupling to the next row ``B[k] = Jb[k] W_k+1 Ja[k+1]^T`` (zero for the last row)."""
    n_loop = m.loop_plate.shape[0]
    sk = row_mask(m, k)
    ck = lever[k]
    W_next = W[(k + 1) % n_loop]
    D = plane_sandwich(ck[0], ck[1], sk, W[k], ck[0], ck[1], sk)
    D = D + plane_sandwich(ck[2], ck[3], sk, W_next, ck[2], ck[3], sk)
    D = wp.mat33(D[0, 0], D[0, 1], D[0, 2], D[1, 0], D[1, 1], D[1, 2], D[2, 0], D[2, 1], D[2, 2] + (1.0 - sk))
    Bk = wp.mat33(0.0)
    if k + 1 < n_rows:
        cn = lever[k + 1]
        Bk = -plane_sandwich(ck[2], ck[3], sk, W_next, cn[0], cn[1], row_mask(m, k + 1))
    return D, Bk


@wp.func
def plate_impulse(m: FishModel, k: int, n_rows: int, lever: LoopLever, lam: LoopVec) -> wp.vec3:
    """``J^T lam`` on the plate at loop position ``k`` in the in-plane coordinates: it is plate
    ``a`` of joint ``k`` (``-Ma^T lam_k``) and plate ``b`` of joint ``k - 1`` (``Mb^T lam_k-1``)."""
    n_loop = m.loop_plate.shape[0]
    p = wp.vec3(0.0)
    if k < n_rows:
        ck = lever[k]
        p = -plane_mul_t(ck[0], ck[1], row_mask(m, k), lam[k])
    kp = (k + n_loop - 1) % n_loop
    if kp < n_rows:
        cp = lever[kp]
        p = p + plane_mul_t(cp[2], cp[3], row_mask(m, kp), lam[kp])
    return p


@wp.func
def chain_step(c: wp.vec4, t: wp.vec3, err: wp.vec3) -> wp.vec3:
    """Out of plane, across one joint (lever terms ``c``, :func:`joint_levers`; row errors
    ``err``, :func:`joint_row_errors`): the correction ``d_b`` of its plate ``b`` (translation
    along n, rotation about e1, e2) that closes the joint's linearised rows, ``Mb d_b - Ma d_a =
    -err``, given plate ``a``'s ``d_a``. With ``Ma = I + e_0 u_a^T`` (``u_a = (0, -c0, -c1)``,
    the out-of-plane levers) and ``Mb = I + e_0 u_b^T`` (``u_b = (0, -c2, -c3)``), ``Mb^-1 =
    I - e_0 u_b^T`` and

        d_b = d_a - err + e_0 ((u_a - u_b) . d_a + u_b . err):

    the tilts carry over less the joint's tilt error, the translation along n picks up the
    tilts' turn about the two levers. Applied to the particular part ``t`` of ``d_a = T_a d_0 +
    t`` (:func:`newton_step`); the part along ``d_0`` only adds ``u_a - u_b`` to ``T``'s first
    row (``solve_joints``)."""
    return wp.vec3(
        t[0] - err[0] + (c[2] - c[0]) * t[1] + (c[3] - c[1]) * t[2] - (c[2] * err[1] + c[3] * err[2]),
        t[1] - err[1],
        t[2] - err[2],
    )


@wp.func
def chain_plate_mass(M: wp.vec4, tau: wp.vec2) -> wp.mat33:
    """``T^T M T``: one plate's out-of-plane mass ``M`` (:func:`plate_plane_terms`) seen from
    the first plate's correction, ``T = [[1, tau0, tau1], [0, 1, 0], [0, 0, 1]]``
    (:func:`chain_step`)."""
    mt0 = M[0] * tau[0]
    mt1 = M[0] * tau[1]
    a01 = mt0 * tau[1] + M[2]
    return wp.mat33(
        M[0], mt0, mt1,
        mt0, mt0 * tau[0] + M[1], a01,
        mt1, a01, mt1 * tau[1] + M[3],
    )  # fmt: skip


@wp.func
def chain_plate_impulse(M: wp.vec4, tau: wp.vec2, t: wp.vec3) -> wp.vec3:
    """``T^T M t`` (:func:`chain_plate_mass`): one plate's part ``t`` of its out-of-plane
    correction, weighted by its mass and seen from the first plate's correction."""
    u = M[0] * t[0]
    return wp.vec3(u, tau[0] * u + M[1] * t[1] + M[2] * t[2], tau[1] * u + M[2] * t[1] + M[3] * t[2])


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
    rot: PlateMat,
    W_in: LoopVec4,
    lever: LoopLever,
    M_out: LoopVec4,
    tau: LoopVec2,
    A_out_inv: wp.mat33,
    Dinv_in: LoopSym,
    B_in: LoopMat,
    F: LoopMat,
    lam_in: LoopVec,
    t_out: LoopVec,
):
    """One Newton step of the joint rows of both planes over the whole loop, from the same
    poses, every plate moved by the sum of the two planes' corrections (poses; velocities by
    that / dt). ``W_in[k]``, ``M_out[k]``: the in-plane inverse mass and the out-of-plane mass
    of the plate at loop position ``k`` (:func:`plate_plane_terms`); ``lever[k]``: joint
    ``k``'s lever terms (:func:`joint_levers`); ``tau[k]``, ``A_out_inv``: the out-of-plane
    chain's map from the first plate's correction and its mass seen from there, inverted
    (:func:`solve_joints`); the rest is work space (one fish's, reused every step), ``rot``
    first: the rotation matrices of the poses ``q``, for the joints' row errors.

    In-plane: ``(J W J^T) lam = -C``, every plate moved by ``W J^T lam``. Joint ``k``'s Jacobian
    is ``Ja = -Ma`` on plate ``a`` (loop position ``k``) and ``Jb = Mb`` on plate ``b`` (``k +
    1``) (:func:`plane_sandwich`). ``J W J^T`` is block tridiagonal (:func:`row_blocks`); a loop's
    rows also couple its last joint to its first (``A[last, 0]``), a cyclic system. The first
    ``mc`` rows (the joints less one for a loop, the joints for a chain) are eliminated down the
    chain, assembled block by block as the elimination runs, storing only what the back
    substitution needs: ``Dinv`` (the eliminated diagonal block, inverted), ``B``, ``lam`` (the
    eliminated right-hand side, then the multiplier) and, for a loop, ``F[i]`` (row ``i``'s
    coupling to the last block, which is eliminated as a border: its Schur complement ``S`` is
    solved last).

    Out of plane (the same ``mc`` joints, a chain; a loop's closing joint is redundant): every
    correction that closes the chain's linearised rows is ``d_k = T_k d_0 + t_k``, ``t_k`` the
    particular one with ``t_0 = 0`` (:func:`chain_step`, in the same pass as the elimination).
    The mass-weighted smallest, ``min sum_k d_k^T M_k d_k``, has ``d_0 = -(sum_k T_k^T M_k
    T_k)^-1 sum_k T_k^T M_k t_k``: the same correction as ``W J^T lam`` of the chain's ``(J W
    J^T) lam = -C`` (``M_k = W_k^-1``), without its elimination."""
    for i in range(m.plate_inv_inertia.shape[0]):  # the poses' rotation matrices, for the row errors
        rot[i] = rotation_matrix(q[i])
    n_loop = m.loop_plate.shape[0]
    n_joints = m.loop_joint_type.shape[0]
    rows_in = n_joints
    cyclic = 0
    if n_joints == n_loop:  # a loop: cyclic in-plane, its closing joint left out of plane
        cyclic = 1
    mc = rows_in - cyclic
    last = rows_in - 1
    S = wp.mat33(0.0)
    s = wp.vec3(0.0)
    B_last = wp.mat33(0.0)
    if cyclic != 0:  # the border: the last joint, from position `last` to position 0
        S, _B = row_blocks(m, last, rows_in, W_in, lever)  # its diagonal block (no next row)
        sl = row_mask(m, last)
        cl = lever[last]
        c0 = lever[0]
        err_last_in, _err_last_out = joint_row_errors(m, last, n, e1, e2, x, q, rot)
        s = -err_last_in
        B_last = -plane_sandwich(cl[2], cl[3], sl, W_in[0], c0[0], c0[1], row_mask(m, 0))
    t = wp.vec3(0.0)  # the out-of-plane particular correction, plate 0's
    t_out[0] = t
    b_out = wp.vec3(0.0)  # sum_k T_k^T M_k t_k
    full_last = row_full(m, last)
    full_prev = wp.int32(0)  # changed in the loop: a dynamic variable
    for i in range(mc):
        err_in, err_out = joint_row_errors(m, i, n, e1, e2, x, q, rot)
        # in-plane row i (its own rows full_i, the previous row's full_prev: a hinge's padding skipped)
        full_i = row_full(m, i)
        Di, Bi = row_blocks(m, i, rows_in, W_in, lever)
        bi = -err_in
        Fi = wp.mat33(0.0)
        if cyclic != 0:
            if i == 0:
                Fi = wp.transpose(B_last)
            if i == mc - 1:
                Fi = Fi + Bi  # row mc-1's coupling to the last block
        if i > 0:
            G = mul_rows(wp.transpose(B_in[i - 1]), sym_unpack(Dinv_in[i - 1]), full_prev, full_i)
            Di = sym_minus_product_rows(Di, G, B_in[i - 1], full_prev, full_i)
            bi = bi - mul_vec_rows(G, lam_in[i - 1], full_prev, full_i)
            if cyclic != 0:
                Fi = Fi - mul_rows(G, F[i - 1], full_prev, full_i)
        Dinv_i = sym_inverse_rows(Di, full_i)  # symmetric to the bit: kept as its upper triangle
        Dinv_in[i] = sym_pack(Dinv_i)
        lam_in[i] = bi
        B_in[i] = Bi
        if cyclic != 0:
            F[i] = Fi
            H = mul_rows(wp.transpose(Fi), Dinv_i, full_i, full_last)
            S = sym_minus_product_rows(S, H, Fi, full_i, full_last)
            s = s - mul_vec_rows(H, bi, full_i, full_last)
        full_prev = full_i
        # out of plane: plate i + 1's particular correction, across joint i
        t = chain_step(lever[i], t, err_out)
        t_out[i + 1] = t
        b_out = b_out + chain_plate_impulse(M_out[i + 1], tau[i + 1], t)
    lam_last = wp.vec3(0.0)
    if cyclic != 0:
        lam_last = mul_vec_rows(sym_inverse_rows(S, full_last), s, full_last, full_last)
        lam_in[last] = lam_last
    nxt_in = wp.vec3(0.0)
    full_next = wp.int32(0)
    for r in range(mc):
        i = mc - 1 - r
        full_i = row_full(m, i)
        bi = lam_in[i]
        if i < mc - 1:
            bi = bi - mul_vec_rows(B_in[i], nxt_in, full_next, full_i)
        if cyclic != 0:
            bi = bi - mul_vec_rows(F[i], lam_last, full_last, full_i)
        nxt_in = mul_vec_rows(sym_unpack(Dinv_in[i]), bi, full_i, full_i)
        lam_in[i] = nxt_in
        full_next = full_i
    d0 = -(A_out_inv @ b_out)  # the first plate's out-of-plane correction
    # every plate moves by the two planes' corrections, in-plane (e1, e2; about n) and out of
    # plane (along n; about e1, e2)
    for k in range(n_loop):
        d_in = plane_inv_mass_mul(W_in[k], plate_impulse(m, k, rows_in, lever, lam_in))
        tk = tau[k]
        t = t_out[k]
        d_out = wp.vec3(d0[0] + tk[0] * d0[1] + tk[1] * d0[2] + t[0], d0[1] + t[1], d0[2] + t[2])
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
    rot: PlateMat,
    W_in: LoopVec4,
    lever: LoopLever,
    M_out: LoopVec4,
    tau: LoopVec2,
    Dinv_in: LoopSym,
    B_in: LoopMat,
    F: LoopMat,
    lam_in: LoopVec,
    t_out: LoopVec,
):
    """``iterations`` Newton steps (:func:`newton_step`, both planes at once) that bring the
    predicted poses ``x, q`` of one fish onto its joints, correcting ``v, w`` by the
    displacement / dt; ``rot`` the plates' rotation matrices at the substep's start. What
    depends on them alone is taken once, into the work space: the plane basis, the plates'
    masses in it (``W_in``, ``M_out``), the joints' lever terms (the Jacobians,
    :func:`joint_levers`) and, out of plane, the chain's map from the first plate's correction
    (``tau[k]``, the first row of ``T_k``, :func:`chain_step`) and ``sum_k T_k^T M_k T_k``,
    inverted. Then ``rot`` is work space too: each Newton step overwrites it with the matrices
    of the poses it corrects (:func:`newton_step`). The orientations are renormalised after the
    steps. ``lam_in`` and ``t_out`` are work space that each Newton step writes before it reads,
    so they may be any arrays whose contents are dead (the kernel passes its load arrays)."""
    inv_dt = 1.0 / dt
    if m.loop_joint_type.shape[0] == 0:
        return
    n, e1, e2 = plane_basis(m, rot)
    n_loop = m.loop_plate.shape[0]
    # joint k joins the plates at loop positions k (its plate a) and k + 1 (its plate b): its
    # levers are written once both plates' frames are known, the closing joint's after the loop
    first_e1 = wp.vec3(0.0)
    first_e2 = wp.vec3(0.0)
    prev_e1 = wp.vec3(0.0)
    prev_e2 = wp.vec3(0.0)
    tk = wp.vec2(0.0)
    A = wp.mat33(0.0)  # sum_k T_k^T M_k T_k
    for k in range(n_loop):
        i = m.loop_plate[k]
        wi, mo, e1_l, e2_l = plate_plane_terms(
            rot[i], m.plate_inv_mass[i], m.plate_inv_inertia[i], m.plate_principal[i], n, e1, e2
        )
        W_in[k] = wi
        M_out[k] = mo
        if k == 0:
            first_e1 = e1_l
            first_e2 = e2_l
        else:
            la = joint_levers(m.loop_anchor_a[k - 1], prev_e1, prev_e2)
            lb = joint_levers(m.loop_anchor_b[k - 1], e1_l, e2_l)
            lever[k - 1] = wp.vec4(la[0], la[1], lb[0], lb[1])
            tk = tk + wp.vec2(lb[0] - la[0], lb[1] - la[1])  # T's first row grows by u_a - u_b
        tau[k] = tk
        A = A + chain_plate_mass(mo, tk)
        prev_e1 = e1_l
        prev_e2 = e2_l
    if m.loop_joint_type.shape[0] == n_loop:  # a loop: its closing joint, from the last plate to the first
        la = joint_levers(m.loop_anchor_a[n_loop - 1], prev_e1, prev_e2)
        lb = joint_levers(m.loop_anchor_b[n_loop - 1], first_e1, first_e2)
        lever[n_loop - 1] = wp.vec4(la[0], la[1], lb[0], lb[1])
    A_out_inv = sym_inverse(A)
    for _it in range(iterations):
        newton_step(
            m, inv_dt, n, e1, e2, x, q, v, w, rot, W_in, lever, M_out, tau, A_out_inv, Dinv_in, B_in, F, lam_in, t_out
        )
    for i in range(m.plate_inv_inertia.shape[0]):
        q[i] = wp.normalize(q[i])
