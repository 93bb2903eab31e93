"""``brain_control``: photosensor, proprioception, clock and the neural network of every fish,
evaluated once per control period (threads ``fish_id``).

Inputs, in order (see ``warpfish.brain`` for the genome layout):
  0-3  photosensor: intensity, bearing / pi, elevation / (pi/2), distance / distance_scale
       (all 0 when the light is outside the field of view), plus N(0, noise^2) each;
  then proprioception: hinge angles * 2 (rad, the 10 hinges) or muscle strains
       (L / L0 - 1) / alpha (the 8 muscles), or nothing;
  then the clock: sin(2 pi f t), cos(2 pi f t), f = f_lo + (f_hi - f_lo) sigmoid(gene).
Layers: dense, hidden activation tanh (0) or relu (1), output tanh; Elman recurrence adds
``R h0(t - 1)`` to the first hidden layer. Output ``u_k`` in [-1, 1] drives pair ``k``:
rest length of a-b = L0 (1 + alpha u_k), of c-d = L0 (1 - alpha u_k).

The light of fish ``f`` is at ``fish_light[f] + fish_light_velocity[f] t`` (m, world; ``t`` the
episode time of the control step, s): a still light has velocity 0. Every evaluation adds the
eye-to-light distance to ``distance_sum`` (for the time-averaged fitness) and keeps the
smallest in ``min_distance``.

A fish whose state is non-finite (or has left a 1 km box) is flagged ``unstable`` for good and
its muscles relax; it never affects other fish.
"""

import warp as wp

from .hinges import hinge_angle
from .sensor import head_frame, photosensor

wp.set_module_options({"enable_backward": False})

ACT_RELU = wp.constant(1)  # any other activation ``kind`` is tanh
PROP_HINGES = wp.constant(1)
PROP_MUSCLES = wp.constant(2)


@wp.func
def activate(x: float, kind: int) -> float:
    if kind == ACT_RELU:
        return wp.max(x, 0.0)
    return wp.tanh(x)


@wp.kernel
def brain_control(
    # model in
    head_left: int,
    head_right: int,
    head_half_length: float,
    joint_type: wp.array(dtype=int),
    joint_parent: wp.array(dtype=int),
    joint_child: wp.array(dtype=int),
    joint_rel_rest: wp.array(dtype=wp.quat),
    joint_axis_child: wp.array(dtype=wp.vec3),
    muscle_plate_a: wp.array(dtype=int),
    muscle_plate_b: wp.array(dtype=int),
    muscle_anchor_a: wp.array(dtype=wp.vec3),
    muscle_anchor_b: wp.array(dtype=wp.vec3),
    muscle_natural_length: wp.array(dtype=float),
    muscle_pair: wp.array(dtype=int),
    muscle_sign: wp.array(dtype=float),
    # sensor and brain parameters
    eye_offset: float,
    distance_scale: float,
    field_of_view: float,
    falloff: float,
    noise: float,
    proprioception: int,
    activation: int,
    layer_sizes: wp.array(dtype=int),
    layer_offsets: wp.array(dtype=int),
    recurrent_offset: int,
    clock_gene: int,
    clock_lo: float,
    clock_hi: float,
    amplitude: float,
    control_dt: float,
    trials: int,
    genomes: wp.array2d(dtype=float),
    fish_light: wp.array(dtype=wp.vec3d),
    fish_light_velocity: wp.array(dtype=wp.vec3),
    fish_seed: wp.array(dtype=int),
    control_step: wp.array(dtype=int),
    # state in
    origin: wp.array(dtype=wp.vec3d),
    plate_q: wp.array2d(dtype=wp.transform),
    # brain state in/out
    context: wp.array2d(dtype=float),
    activations: wp.array3d(dtype=float),
    min_distance: wp.array(dtype=float),
    distance_sum: wp.array(dtype=float),
    unstable: wp.array(dtype=int),
    # out
    distance: wp.array(dtype=float),
    muscle_rest_length: wp.array2d(dtype=float),
):
    fish = wp.tid()
    n_muscles = muscle_natural_length.shape[0]
    for p in range(plate_q.shape[1]):
        x = wp.transform_get_translation(plate_q[fish, p])
        if not (wp.isfinite(x[0]) and wp.isfinite(x[1]) and wp.isfinite(x[2])) or wp.length(x) > 1.0e3:
            unstable[fish] = 1
    if unstable[fish] != 0:
        for m in range(n_muscles):
            muscle_rest_length[fish, m] = muscle_natural_length[m]
        return

    g = fish / trials
    step = control_step[0]
    # -- photosensor
    nose, heading, left, up = head_frame(plate_q[fish, head_left], plate_q[fish, head_right], head_half_length)
    eye = nose - heading * eye_offset
    # in the fish's own frame (plate_q is relative to its origin): the light's offset from the
    # origin is taken in float64, so the sensing is as fine 1,000 km out as at the origin
    light = wp.vec3(fish_light[fish] - origin[fish]) + fish_light_velocity[fish] * (float(step) * control_dt)
    intensity, bearing, elevation, dist = photosensor(eye, heading, left, up, light, field_of_view, falloff)
    distance[fish] = dist
    min_distance[fish] = wp.min(min_distance[fish], dist)
    distance_sum[fish] = distance_sum[fish] + dist
    seen = wp.where(intensity > 0.0, 1.0, 0.0)
    rng = wp.rand_init(fish_seed[fish], step * 64)
    activations[fish, 0, 0] = intensity + noise * wp.randn(rng)
    activations[fish, 0, 1] = seen * bearing / wp.pi + noise * wp.randn(rng)
    activations[fish, 0, 2] = seen * elevation / (0.5 * wp.pi) + noise * wp.randn(rng)
    activations[fish, 0, 3] = seen * dist / distance_scale + noise * wp.randn(rng)
    k = wp.int32(4)
    # -- proprioception
    if proprioception == PROP_HINGES:
        for j in range(joint_type.shape[0]):
            if joint_type[j] == 1:
                qp = wp.transform_get_rotation(plate_q[fish, joint_parent[j]])
                qc = wp.transform_get_rotation(plate_q[fish, joint_child[j]])
                activations[fish, 0, k] = 2.0 * hinge_angle(qp, qc, joint_rel_rest[j], joint_axis_child[j])
                k += 1
    if proprioception == PROP_MUSCLES:
        for m in range(n_muscles):
            pa = wp.transform_point(plate_q[fish, muscle_plate_a[m]], muscle_anchor_a[m])
            pb = wp.transform_point(plate_q[fish, muscle_plate_b[m]], muscle_anchor_b[m])
            strain = wp.length(pb - pa) / muscle_natural_length[m] - 1.0
            activations[fish, 0, k] = strain / wp.max(amplitude, 1.0e-6)
            k += 1
    # -- clock
    if clock_gene >= 0:
        s = 1.0 / (1.0 + wp.exp(-genomes[g, clock_gene]))
        f = clock_lo + (clock_hi - clock_lo) * s
        phase = 2.0 * wp.pi * f * float(step) * control_dt
        activations[fish, 0, k] = wp.sin(phase)
        activations[fish, 0, k + 1] = wp.cos(phase)

    # -- dense layers: inputs stay in activations[fish, 0]; layers ping-pong between 1 and 2
    n_layers = layer_sizes.shape[0] - 1
    for layer in range(n_layers):
        n_in = layer_sizes[layer]
        n_out = layer_sizes[layer + 1]
        w0 = layer_offsets[layer]
        b0 = w0 + n_out * n_in
        src = wp.int32(0)
        if layer > 0:
            src = 1 + (layer + 1) % 2
        dst = 1 + layer % 2
        for o in range(n_out):
            acc = genomes[g, b0 + o]
            for i in range(n_in):
                acc += genomes[g, w0 + o * n_in + i] * activations[fish, src, i]
            if layer == 0 and recurrent_offset >= 0:
                for r in range(n_out):
                    acc += genomes[g, recurrent_offset + o * n_out + r] * context[fish, r]
            if layer == n_layers - 1:
                acc = wp.tanh(acc)
            else:
                acc = activate(acc, activation)
            activations[fish, dst, o] = acc
        if layer == 0 and recurrent_offset >= 0:
            for o in range(n_out):
                context[fish, o] = activations[fish, dst, o]

    out = 1 + (n_layers - 1) % 2
    for m in range(n_muscles):
        u = activations[fish, out, muscle_pair[m]]
        muscle_rest_length[fish, m] = muscle_natural_length[m] * (1.0 + amplitude * muscle_sign[m] * u)
