"""Contact in a tank: plate against wall, plate against obstacle, plate against a plate of
another fish of the same tank (``wp.func``s and the ``Tank`` struct).

The contact shape of a plate is its mid-plane rectangle (half extents ``hx`` along its length,
``hz`` along its height) swept by a sphere of half its thickness ``r``: the plate's box with
rounded edges. A contact is a spring-damper along the contact normal at the contact point,
pushing only: ``f = max(0, k depth - c v_n)``, ``depth`` the overlap (m), ``v_n`` the normal
velocity of approach's negative (m/s), with the stiffness and damping of a contact frequency
``f_c`` and damping ratio ``zeta`` for the plate's mass ``m`` (of a pair of plates: their
reduced mass): ``k = m (2 pi f_c)^2``, ``c = 2 zeta m (2 pi f_c)``. The loads are explicit (at
the poses at the substep's start, as the muscles are), so ``2 pi f_c dt`` stays below 1 (the
scene refuses more).

- Walls (:class:`.enums.TankWalls`): a box's six inner faces, or a vertical cylinder with its
  floor and ceiling. The deepest point of a rectangle past a plane, or outside a cylinder, is
  one of its corners (the farthest point of a convex set from a plane or an axis is a vertex),
  so each of the four corners is tested against each face: exact for the rounded box.
- Obstacles: a sphere (the rectangle's closest point to its centre, exact) and a vertical post
  (a cylinder spanning the tank's height: the closest points of the rectangle and the post's
  axis by alternating projection, two rounds, exact for an upright plate).
- Another fish's plate: the closest points of the two rectangles by alternating projection
  (two rounds from the first plate's centre). The pair is always computed in one canonical
  order -- the lower fish index first, in that fish's frame, from the poses both threads read
  from the same global arrays -- so both fish's threads get the same bits and apply exactly
  opposite forces at the same point: the pair's momentum and angular momentum are conserved
  to the rounding of the velocity update.

Broad phase: each fish's bounding sphere (``fish_bound``, computed once per substep from the
state for every fish) against every other fish of its tank, in the tank's fish order, then
each pair of plates' bounding spheres; only then the narrow phase. The order of the sums is
fixed by the fish and plate indices within the tank, so a tank's result does not depend on
where it sits in the batch.
"""

from typing import Any

import warp as wp

from .enums import TankWalls
from .fish_model import FishModel

wp.set_module_options({"enable_backward": False})


@wp.struct
class Tank:
    """The tanks of a batch (model in; built by :class:`warpfish.tank_device.DeviceTanks`).
    ``fish`` 1 with ``walls`` NONE and no obstacles: every fish alone, no contact at all."""

    fish: int  # fish per tank: fish f swims in tank f / fish
    walls: int  # TankWalls
    centre: wp.vec3d  # m, world: the centre of every tank (each tank is a world of its own)
    half_size: wp.vec3  # m: half the box's extents (a cylinder: radius, radius, half height)
    post_half_height: float  # m: the posts span centre z +- this
    cylinders: wp.array2d(dtype=wp.vec3)  # [tanks, C] posts: x, y (m, from the centre), radius (m; 0: no post)
    spheres: wp.array2d(dtype=wp.vec4)  # [tanks, S] x, y, z (m, from the centre), radius (m)
    fish_contact: int  # 1: the plates of different fish of a tank push each other apart
    omega2: float  # (2 pi f_c)^2 (1/s^2): stiffness per kg
    damping: float  # 2 zeta (2 pi f_c) (1/s): damping per kg
    bound: wp.array(dtype=wp.vec4)  # [fish] each fish's bounding sphere: centre (m, own frame), radius (m)


@wp.func
def closest_on_plate(c: wp.vec3, ex: wp.vec3, ez: wp.vec3, hx: float, hz: float, p: wp.vec3) -> wp.vec3:
    """The point of the rectangle (centre ``c``, unit axes ``ex``, ``ez``, half extents ``hx``,
    ``hz``) closest to ``p``."""
    d = p - c
    s = wp.clamp(wp.dot(d, ex), -hx, hx)
    t = wp.clamp(wp.dot(d, ez), -hz, hz)
    return c + ex * s + ez * t


@wp.func
def push(depth: float, n: wp.vec3, v_point: wp.vec3, mass: float, tank: Tank) -> wp.vec3:
    """The contact force (N) on a body of ``mass`` (kg) whose point moves at ``v_point`` (m/s),
    ``depth`` (m) into a contact whose normal ``n`` points away from what it touches."""
    fn = mass * (tank.omega2 * depth - tank.damping * wp.dot(v_point, n))
    return n * wp.max(fn, 0.0)


@wp.func
def wall_depth(tank: Tank, p: wp.vec3, r: float):
    """(depth, normal) of the sphere of radius ``r`` at ``p`` (m, from the tank's centre)
    against the deepest wall face it overlaps (depth <= 0: none)."""
    h = tank.half_size
    best = wp.float32(0.0)
    n = wp.vec3(0.0)
    if tank.walls == TankWalls.BOX:
        for a in range(3):
            lo = r - (p[a] + h[a])  # past the face at -h[a]
            hi = r - (h[a] - p[a])  # past the face at +h[a]
            if lo > best:
                best = lo
                n = wp.vec3(0.0)
                n[a] = 1.0
            if hi > best:
                best = hi
                n = wp.vec3(0.0)
                n[a] = -1.0
    elif tank.walls == TankWalls.CYLINDER:
        rho = wp.sqrt(p[0] * p[0] + p[1] * p[1])
        side = r - (h[0] - rho)
        if side > best and rho > 0.0:
            best = side
            n = wp.vec3(-p[0] / rho, -p[1] / rho, 0.0)
        lo = r - (p[2] + h[2])
        hi = r - (h[2] - p[2])
        if lo > best:
            best = lo
            n = wp.vec3(0.0, 0.0, 1.0)
        if hi > best:
            best = hi
            n = wp.vec3(0.0, 0.0, -1.0)
    return best, n


@wp.func
def fish_bound(m: FishModel, x: wp.array(dtype=wp.vec3)) -> wp.vec4:
    """A fish's bounding sphere from its plate centres ``x`` (m, its own frame): the centroid of
    the centres and the radius (m) that holds every plate's contact shape."""
    n = m.plate_mass.shape[0]
    c = wp.vec3(0.0)
    for i in range(n):
        c += x[i]
    c = c / float(n)
    r = wp.float32(0.0)
    for i in range(n):
        r = wp.max(r, wp.length(x[i] - c) + m.plate_reach[i])
    return wp.vec4(c[0], c[1], c[2], r)


@wp.func
def near_walls(tank: Tank, c: wp.vec3, rho: float) -> bool:
    """Whether the sphere of radius ``rho`` at ``c`` (m, from the tank's centre) reaches a wall."""
    h = tank.half_size
    near = wp.bool(False)
    if tank.walls == TankWalls.BOX:
        near = wp.abs(c[0]) + rho > h[0] or wp.abs(c[1]) + rho > h[1] or wp.abs(c[2]) + rho > h[2]
    elif tank.walls == TankWalls.CYLINDER:
        near = wp.sqrt(c[0] * c[0] + c[1] * c[1]) + rho > h[0] or wp.abs(c[2]) + rho > h[2]
    return near


@wp.func
def add_load(i: int, f: wp.vec3, point: wp.vec3, x: wp.array(dtype=wp.vec3), force: wp.array(dtype=wp.vec3),
             torque: wp.array(dtype=wp.vec3)):  # fmt: skip
    """Add the force ``f`` (N) at ``point`` (m) to plate ``i`` (centre ``x[i]``)."""
    force[i] = force[i] + f
    torque[i] = torque[i] + wp.cross(point - x[i], f)


@wp.func
def world_loads(
    m: FishModel,
    tank: Tank,
    tank_id: int,
    offset: wp.vec3,
    x: wp.array(dtype=wp.vec3),
    rot: wp.array(dtype=wp.mat33),
    v: wp.array(dtype=wp.vec3),
    w: wp.array(dtype=wp.vec3),
    force: wp.array(dtype=wp.vec3),
    torque: wp.array(dtype=wp.vec3),
) -> float:
    """Add the walls' and obstacles' contact forces on every plate of one fish (positions ``x``
    relative to its origin, ``offset`` (m) the origin's position from the tank's centre) to
    ``force`` / ``torque``; returns the deepest overlap (m, 0: none)."""
    deepest = wp.float32(0.0)
    n_cyl = tank.cylinders.shape[1]
    n_sph = tank.spheres.shape[1]
    for i in range(m.plate_mass.shape[0]):
        he = m.plate_half_extent[i]
        hx = he[0]
        r = he[1]
        hz = he[2]
        R = rot[i]
        ex = wp.vec3(R[0, 0], R[1, 0], R[2, 0])
        ez = wp.vec3(R[0, 2], R[1, 2], R[2, 2])
        c = x[i] + offset
        mass = m.plate_mass[i]
        rho = m.plate_reach[i]  # every point of the plate's contact shape is within rho of c
        if near_walls(tank, c, rho):
            for k in range(4):
                sx = wp.where(k % 2 == 0, -hx, hx)
                sz = wp.where(k < 2, -hz, hz)
                p = c + ex * sx + ez * sz
                depth, n = wall_depth(tank, p, r)
                if depth > 0.0:
                    deepest = wp.max(deepest, depth)
                    vp = v[i] + wp.cross(w[i], p - c)
                    add_load(i, push(depth, n, vp, mass, tank), p - offset, x, force, torque)
        for k in range(n_sph):
            s = tank.spheres[tank_id, k]
            centre = wp.vec3(s[0], s[1], s[2])
            if wp.length(c - centre) >= s[3] + rho:
                continue
            p = closest_on_plate(c, ex, ez, hx, hz, centre)
            d = p - centre
            dist = wp.length(d)
            depth = s[3] + r - dist
            if depth > 0.0:
                n = wp.where(dist > 1.0e-9, d / wp.max(dist, 1.0e-9), wp.normalize(c - centre))
                deepest = wp.max(deepest, depth)
                vp = v[i] + wp.cross(w[i], p - c)
                add_load(i, push(depth, n, vp, mass, tank), p - offset, x, force, torque)
        for k in range(n_cyl):
            post = tank.cylinders[tank_id, k]
            if post[2] <= 0.0:
                continue  # radius 0: an unused slot
            if wp.sqrt((c[0] - post[0]) * (c[0] - post[0]) + (c[1] - post[1]) * (c[1] - post[1])) >= post[2] + rho:
                continue
            zb = -tank.post_half_height
            zt = tank.post_half_height
            q = wp.vec3(post[0], post[1], wp.clamp(c[2], zb, zt))
            p = closest_on_plate(c, ex, ez, hx, hz, q)
            for _round in range(2):
                q = wp.vec3(post[0], post[1], wp.clamp(p[2], zb, zt))
                p = closest_on_plate(c, ex, ez, hx, hz, q)
            d = p - q
            dist = wp.length(d)
            depth = post[2] + r - dist
            if depth > 0.0:
                away = c - q
                away = wp.vec3(away[0], away[1], 0.0)
                n = wp.where(dist > 1.0e-9, d / wp.max(dist, 1.0e-9), wp.normalize(away))
                deepest = wp.max(deepest, depth)
                vp = v[i] + wp.cross(w[i], p - c)
                add_load(i, push(depth, n, vp, mass, tank), p - offset, x, force, torque)
    return deepest


@wp.func
def pair_contact(
    m: FishModel,
    tank: Tank,
    a: int,
    qa: wp.transform,
    va: wp.vec3,
    wa: wp.vec3,
    b: int,
    qb: wp.transform,
    vb: wp.vec3,
    wb: wp.vec3,
):
    """Contact of plate ``a`` (pose ``qa``, velocities ``va``, ``wa``) and plate ``b`` of the
    other fish (pose ``qb`` in ``a``'s fish frame): (depth (m, <= 0: none), the force on ``b``
    (N; ``a`` takes its opposite), the contact point (m, ``a``'s fish frame))."""
    hea = m.plate_half_extent[a]
    heb = m.plate_half_extent[b]
    ca = wp.transform_get_translation(qa)
    cb = wp.transform_get_translation(qb)
    ra = wp.transform_get_rotation(qa)
    rb = wp.transform_get_rotation(qb)
    exa = wp.quat_rotate(ra, wp.vec3(1.0, 0.0, 0.0))
    eza = wp.quat_rotate(ra, wp.vec3(0.0, 0.0, 1.0))
    exb = wp.quat_rotate(rb, wp.vec3(1.0, 0.0, 0.0))
    ezb = wp.quat_rotate(rb, wp.vec3(0.0, 0.0, 1.0))
    pb = closest_on_plate(cb, exb, ezb, heb[0], heb[2], ca)
    pa = closest_on_plate(ca, exa, eza, hea[0], hea[2], pb)
    for _round in range(2):
        pb = closest_on_plate(cb, exb, ezb, heb[0], heb[2], pa)
        pa = closest_on_plate(ca, exa, eza, hea[0], hea[2], pb)
    d = pb - pa
    dist = wp.length(d)
    depth = hea[1] + heb[1] - dist
    f = wp.vec3(0.0)
    point = (pa + pb) * 0.5
    if depth > 0.0:
        n = wp.where(dist > 1.0e-9, d / wp.max(dist, 1.0e-9), wp.normalize(cb - ca))
        ma = m.plate_mass[a]
        mb = m.plate_mass[b]
        mass = ma * mb / (ma + mb)
        v_rel = (vb + wp.cross(wb, point - cb)) - (va + wp.cross(wa, point - ca))
        f = push(depth, n, v_rel, mass, tank)
    return depth, f, point


@wp.func
def fish_loads(
    m: FishModel,
    tank: Tank,
    fish: int,
    base: int,
    plate_q: Any,
    plate_v: Any,
    plate_w: Any,
    origin: Any,
    bound: Any,
    x: wp.array(dtype=wp.vec3),
    force: wp.array(dtype=wp.vec3),
    torque: wp.array(dtype=wp.vec3),
) -> float:
    """Add the contact forces of the other fish of ``fish``'s tank on its plates (centres ``x``,
    its own frame) to ``force`` / ``torque``, from the state of every fish at the substep's
    start: ``plate_q`` [fish, plate] (``wp.transform``), ``plate_v``, ``plate_w`` [fish, plate]
    (``wp.vec3``), ``origin`` [fish] (``wp.vec3d``) and the bounding spheres ``bound`` [fish]
    (``wp.vec4``), each indexed by the fish's index less ``base``: the state's global arrays
    (``base`` 0), or a thread block's shared tiles of its tanks' fish (``base`` its first fish).
    Returns the deepest overlap (m, 0: none)."""
    deepest = wp.float32(0.0)
    first = (fish / tank.fish) * tank.fish
    n_plates = m.plate_mass.shape[0]
    for k in range(tank.fish):
        other = first + k
        if other == fish:
            continue
        # canonical order: the lower fish index is "a", everything in its frame
        lo = wp.min(fish, other) - base
        hi = wp.max(fish, other) - base
        off = wp.vec3(origin[hi] - origin[lo])
        bl = bound[lo]
        bh = bound[hi]
        gap = wp.vec3(bh[0], bh[1], bh[2]) + off - wp.vec3(bl[0], bl[1], bl[2])
        reach = bl[3] + bh[3]
        if wp.dot(gap, gap) >= reach * reach:
            continue
        # a pair of plates is tested only where each plate's sphere reaches the other fish's
        # bounding sphere and the two plates' spheres meet: one condition, computed in the
        # canonical frame, so both fish's threads test the same pairs
        centre_l = wp.vec3(bl[0], bl[1], bl[2])
        centre_h = wp.vec3(bh[0], bh[1], bh[2]) + off
        own_is_lo = fish - base == lo
        for i in range(n_plates):
            ci = wp.transform_get_translation(plate_q[wp.where(own_is_lo, lo, hi), i])
            if not own_is_lo:
                ci = ci + off
            ri = m.plate_reach[i]
            far = wp.where(own_is_lo, centre_h, centre_l) - ci
            far_r = wp.where(own_is_lo, bh[3], bl[3]) + ri
            if wp.dot(far, far) >= far_r * far_r:
                continue
            for j in range(n_plates):
                pa = i
                pb = j
                if not own_is_lo:
                    pa = j
                    pb = i
                qa = plate_q[lo, pa]
                qh = plate_q[hi, pb]
                qb = wp.transform(wp.transform_get_translation(qh) + off, wp.transform_get_rotation(qh))
                ca = wp.transform_get_translation(qa)
                cb = wp.transform_get_translation(qb)
                ra_p = m.plate_reach[pa]
                rb_p = m.plate_reach[pb]
                to_h = centre_h - ca
                to_l = centre_l - cb
                if wp.dot(to_h, to_h) >= (bh[3] + ra_p) * (bh[3] + ra_p):
                    continue
                if wp.dot(to_l, to_l) >= (bl[3] + rb_p) * (bl[3] + rb_p):
                    continue
                sep = cb - ca
                reach_p = ra_p + rb_p
                if wp.dot(sep, sep) >= reach_p * reach_p:
                    continue
                depth, f, point = pair_contact(
                    m, tank, pa, qa, plate_v[lo, pa], plate_w[lo, pa], pb, qb, plate_v[hi, pb], plate_w[hi, pb]
                )
                if depth > 0.0:
                    deepest = wp.max(deepest, depth)
                    if own_is_lo:
                        add_load(i, -f, point, x, force, torque)
                    else:
                        add_load(i, f, point - off, x, force, torque)
    return deepest


# -- senses (the brain's neighbour and range inputs, kernels/brain.py) ----------------------


@wp.func
def ray_plane(p: wp.vec3, d: wp.vec3, a: int, at: float, t_max: float) -> float:
    """Distance along the ray ``p + t d`` (``d`` unit) to the plane ``x[a] = at``, for t in
    (0, ``t_max``], else ``t_max``."""
    t = t_max
    if d[a] != 0.0:
        s = (at - p[a]) / d[a]
        if s > 0.0 and s < t:
            t = s
    return t


@wp.func
def ray_circle(px: float, py: float, dx: float, dy: float, cx: float, cy: float, r: float, inside: int,
               t_max: float) -> float:  # fmt: skip
    """Distance along the horizontal ray (``dx``, ``dy`` per unit of its length) from (``px``,
    ``py``) to the circle of radius ``r`` about (``cx``, ``cy``): its nearer crossing from
    outside (``inside`` 0), its farther one from inside (1); ``t_max`` if none is nearer."""
    ox = px - cx
    oy = py - cy
    a = dx * dx + dy * dy
    t = t_max
    if a > 0.0:
        b = ox * dx + oy * dy
        c = ox * ox + oy * oy - r * r
        disc = b * b - a * c
        if disc >= 0.0:
            root = wp.sqrt(disc)
            s = (-b - root) / a
            if inside != 0:
                s = (-b + root) / a
            if s > 0.0 and s < t:
                t = s
    return t


@wp.func
def ray_sphere(p: wp.vec3, d: wp.vec3, c: wp.vec3, r: float, t_max: float) -> float:
    """Distance along the ray ``p + t d`` (``d`` unit) to the sphere (centre ``c``, radius
    ``r``) from outside; ``t_max`` if none is nearer."""
    o = p - c
    b = wp.dot(o, d)
    disc = b * b - (wp.dot(o, o) - r * r)
    t = t_max
    if disc >= 0.0:
        s = -b - wp.sqrt(disc)
        if s > 0.0 and s < t:
            t = s
    return t


@wp.func
def ray_plate(p: wp.vec3, d: wp.vec3, X: wp.transform, he: wp.vec3, t_max: float) -> float:
    """Distance along the ray ``p + t d`` to the plate of pose ``X`` and half extents ``he``
    (its mid-plane rectangle); ``t_max`` if none is nearer."""
    q = wp.transform_get_rotation(X)
    c = wp.transform_get_translation(X)
    n = wp.quat_rotate(q, wp.vec3(0.0, 1.0, 0.0))
    t = t_max
    dn = wp.dot(d, n)
    if wp.abs(dn) > 1.0e-9:
        s = wp.dot(c - p, n) / dn
        if s > 0.0 and s < t:
            hit = p + d * s - c
            if wp.abs(wp.dot(hit, wp.quat_rotate(q, wp.vec3(1.0, 0.0, 0.0)))) <= he[0]:
                if wp.abs(wp.dot(hit, wp.quat_rotate(q, wp.vec3(0.0, 0.0, 1.0)))) <= he[2]:
                    t = s
    return t


@wp.func
def ray_world(tank: Tank, tank_id: int, p: wp.vec3, d: wp.vec3, t_max: float) -> float:
    """Distance along the ray ``p + t d`` (m, from the tank's centre; ``d`` unit) to the first
    wall or obstacle of tank ``tank_id``; ``t_max`` if none is nearer."""
    t = t_max
    h = tank.half_size
    if tank.walls == TankWalls.BOX:
        for a in range(3):
            t = ray_plane(p, d, a, h[a], t)
            t = ray_plane(p, d, a, -h[a], t)
    elif tank.walls == TankWalls.CYLINDER:
        t = ray_circle(p[0], p[1], d[0], d[1], 0.0, 0.0, h[0], 1, t)
        t = ray_plane(p, d, 2, h[2], t)
        t = ray_plane(p, d, 2, -h[2], t)
    for k in range(tank.cylinders.shape[1]):
        post = tank.cylinders[tank_id, k]
        if post[2] <= 0.0:
            continue
        s = ray_circle(p[0], p[1], d[0], d[1], post[0], post[1], post[2], 0, t)
        z = p[2] + d[2] * s
        if s < t and wp.abs(z) <= tank.post_half_height:
            t = s
    for k in range(tank.spheres.shape[1]):
        sph = tank.spheres[tank_id, k]
        t = ray_sphere(p, d, wp.vec3(sph[0], sph[1], sph[2]), sph[3], t)
    return t
