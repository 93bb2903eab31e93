"""``brain_control``: photosensor, proprioception, clock and the neural network of every fish,
evaluated once per control period (threads ``fish_id``).

Parameters, grouped as the substep kernels group theirs (model in / data in / data out):
``m`` (:class:`.fish_model.FishModel`, the body), ``net`` (:class:`Network`: the layout and
weights of the network), ``sensor`` (:class:`Sensor`: the eye), ``episode``
(:class:`Episode`: each fish's light path, noise seed and the control clock), the state's
``plate_q`` and ``origin``, ``data`` (:class:`BrainData`: the network's activations and
memory and the distance record, in and out) and the control's ``muscle_rest_length`` (out).
:class:`warpfish.brain.Brain` builds the structs once.

Inputs, in order (see ``warpfish.brain`` for the genome layout):
  the photosensor: one input per entry of ``[sensor] inputs`` (:class:`.enums.SensorInput`:
       intensity, bearing / pi, elevation / (pi/2), the light direction's forward, left and
       up components in the head frame, distance / distance_scale; all 0 when the light is
       outside the field of view), each plus N(0, noise^2);
  then the tank's senses (:func:`tank_senses`): per neighbour sector the nearest tank mate's
       distance and relative heading, per range ray the distance to what it hits;
  then proprioception: hinge angles * 2 (rad, the 10 hinges) or muscle strains
       (L / L0 - 1) / alpha (the 8 muscles), or nothing (:class:`.enums.Proprioception`);
  then the clock: sin(2 pi f t), cos(2 pi f t), f = f_lo + (f_hi - f_lo) sigmoid(gene);
  then, with ``[brain] modulation``, every photosensor and tank-sense input times sin and
       times cos of the clock (sigma-pi inputs: the senses set the gait's amplitude and phase,
       not only its mean).
Layers: dense, hidden activation tanh or relu (:class:`.enums.Activation`), output tanh;
Elman recurrence adds ``R h0(t - 1)`` to the first hidden layer. Output ``u_k`` in [-1, 1]
drives pair ``k``: rest length of a-b = L0 (1 + alpha u_k), of c-d = L0 (1 - alpha u_k).

The light of fish ``f`` (:func:`light_position`, float64, m, world) starts at
``light_start[f]``; with ``light_speed`` > 0 it moves at that speed along a path of circular
arcs, ``light_path[f, k]`` = (x, y, heading, turn rate) at the start of arc ``k``, each arc
``light_interval`` s long (the last one open-ended; a turn rate of 0 is a straight line), at
the start's height (:mod:`warpfish.lights` draws the paths). The eye is computed from
``plate_q``, whose translations are relative to the fish's ``origin`` (m, world, float64), so
the light is brought into that frame in float64 (:func:`eye_and_light`). Every evaluation adds
the eye-to-light distance to ``distance_sum`` (for the time-averaged fitness) and keeps the
smallest in ``min_distance``.

A fish whose state is non-finite (or has left a 1 km box) is flagged ``unstable`` for good and
its muscles relax; it never affects other fish.

The body of the kernel is a sequence of ``wp.func``: :func:`state_is_bad`,
:func:`sense` (:func:`eye_and_light`, then :func:`.sensor.photosensor` and
:func:`sensor_input`), :func:`proprioception_inputs`, :func:`clock_inputs`,
:func:`modulation_inputs`, :func:`dense_layers` and :func:`muscle_outputs`.
"""

import warp as wp

from .enums import Activation, JointType, Proprioception, SensorInput
from .fish_model import FishModel
from .hinges import hinge_angle
from .sensor import head_frame, photosensor
from .tank import Tank, ray_plate, ray_world

wp.set_module_options({"enable_backward": False})


@wp.struct
class Network:
    """The network of every genome (model in; see :mod:`warpfish.brain` for the genome layout)."""

    genomes: wp.array2d(dtype=float)  # [P, G] fish f runs genome f // trials
    trials: int  # fish per genome
    layer_sizes: wp.array(dtype=int)  # [L + 1] inputs, hidden layers, outputs (one per muscle pair)
    layer_offsets: wp.array(dtype=int)  # [L] genome index of W_l [n_out, n_in] row-major; b_l [n_out] follows
    recurrent_offset: int  # genome index of the Elman R [h0, h0]; -1: no recurrence
    clock_gene: int  # genome index of the clock gene; -1: no clock inputs
    clock_lo: float  # Hz, the clock frequency at sigmoid(gene) = 0
    clock_hi: float  # Hz, at sigmoid(gene) = 1
    activation: int  # Activation of the hidden layers (the output layer is tanh)
    proprioception: int  # Proprioception: the inputs after the photosensor's
    modulation: int  # 1: every sense input (photosensor, tank) times each clock input, after the clock
    amplitude: float  # alpha: rest lengths L0 (1 +- alpha u); also scales the muscle-strain inputs


@wp.struct
class Sensor:
    """The photosensor on the head (model in; ``[sensor]`` and the nose plates)."""

    head_left: int  # plate index of the left nose plate
    head_right: int  # plate index of the right nose plate
    head_half_length: float  # m: half the nose plates' length (the nose is at x = -half in their frames)
    eye_offset: float  # m: the eye is this far behind the nose along the heading
    distance_scale: float  # m: the distance input is distance / distance_scale
    field_of_view: float  # rad: full angle of the cone about the heading that the eye sees
    falloff: float  # m: intensity 1 / (1 + (d / falloff)^2); 0: intensity 1 when seen
    noise: float  # standard deviation of the Gaussian noise on each photosensor input
    inputs: wp.array(dtype=int)  # [n] SensorInput of each photosensor input, in order
    body_length: float  # m: the neighbour sense's unit
    neighbours: int  # K sectors of the neighbour sense (0: none)
    neighbour_range: float  # body lengths: how far it reaches (eye to eye)
    rays: int  # range rays (0: none)
    ray_range: float  # m: how far they reach
    ray_spread: float  # rad: the full angle of their fan about the heading
    fish_reach: float  # m: no point of a fish's plates is farther than this from its first plate's centre


@wp.struct
class Episode:
    """Each fish's episode (data in; set by :meth:`warpfish.brain.Brain.reset`)."""

    light_start: wp.array(dtype=wp.vec3d)  # [F] m, world (float64): the light at time 0
    light_path: wp.array2d(dtype=wp.vec4d)  # [F, S] each arc's start: x, y (m, world), heading (rad), turn rate (rad/s)
    light_speed: wp.float64  # m/s along the path; 0: the light stays at light_start
    light_interval: wp.float64  # s: the duration of each arc (the last one has none)
    seed: wp.array(dtype=int)  # [F] noise seed
    control_step: wp.array(dtype=int)  # [1] control steps taken in the episode (the clock)
    control_dt: float  # s: one control period (episode time = control_step * control_dt)


@wp.struct
class BrainData:
    """Each fish's brain state (data in and out; cleared by :meth:`warpfish.brain.Brain.reset`)."""

    context: wp.array2d(dtype=float)  # [F, h0] Elman context: the first hidden layer's last output
    activations: wp.array3d(dtype=float)  # [F, 3, width] row 0 the inputs; layers ping-pong in rows 1, 2
    distance: wp.array(dtype=float)  # [F] m: eye to light at the last evaluation
    min_distance: wp.array(dtype=float)  # [F] m: the smallest distance of the episode
    distance_sum: wp.array(dtype=float)  # [F] m: the sum of the distances of the episode's evaluations
    unstable: wp.array(dtype=int)  # [F] 1 once the fish's state was non-finite, for good


@wp.func
def activate(x: float, kind: int) -> float:
    """A hidden layer's activation (``kind``: :class:`.enums.Activation`)."""
    if kind == Activation.RELU:
        return wp.max(x, 0.0)
    return wp.tanh(x)


@wp.func
def state_is_bad(plate_q: wp.array2d(dtype=wp.transform), fish: int) -> bool:
    """Whether any plate position of ``fish`` is non-finite or more than 1 km from the fish's own
    origin (a body that has fallen apart: the origin follows the fish within ~1 m)."""
    bad = wp.bool(False)
    for p in range(plate_q.shape[1]):
        x = wp.transform_get_translation(plate_q[fish, p])
        if not (wp.isfinite(x[0]) and wp.isfinite(x[1]) and wp.isfinite(x[2])) or wp.length(x) > 1.0e3:
            bad = True
    return bad


@wp.func
def light_position(episode: Episode, fish: int, t: wp.float64) -> wp.vec3d:
    """The light of ``fish`` at episode time ``t`` (s): m, world, float64 (see the module doc)."""
    start = episode.light_start[fish]
    if episode.light_speed == wp.float64(0.0):
        return start
    interval = episode.light_interval
    k = wp.min(int(t / interval), episode.light_path.shape[1] - 1)
    arc = episode.light_path[fish, k]
    s = t - wp.float64(k) * interval
    v = episode.light_speed
    heading = arc[2]
    turn = arc[3]
    dx = v * s * wp.cos(heading)
    dy = v * s * wp.sin(heading)
    if wp.abs(turn) > wp.float64(1.0e-9):
        dx = v / turn * (wp.sin(heading + turn * s) - wp.sin(heading))
        dy = v / turn * (wp.cos(heading) - wp.cos(heading + turn * s))
    return wp.vec3d(arc[0] + dx, arc[1] + dy, start[2])


@wp.func
def eye_and_light(
    sensor: Sensor,
    episode: Episode,
    plate_q: wp.array2d(dtype=wp.transform),
    origin: wp.array(dtype=wp.vec3d),
    fish: int,
    step: int,
):
    """(eye, heading, left, up, light) of ``fish`` at control step ``step``: the eye's position
    and frame from the nose plates, and the light's position, both relative to the fish's
    origin (m; the light is world + velocity * time, taken to the origin in float64)."""
    nose, heading, left, up = head_frame(
        plate_q[fish, sensor.head_left], plate_q[fish, sensor.head_right], sensor.head_half_length
    )
    eye = nose - heading * sensor.eye_offset
    # the light's offset from the origin is taken in float64, so that the sensing is as fine
    # 1,000 km out as at the origin
    t = wp.float64(step) * wp.float64(episode.control_dt)
    light = wp.vec3(light_position(episode, fish, t) - origin[fish])
    return eye, heading, left, up, light


@wp.func
def sensor_input(
    kind: int, intensity: float, bearing: float, elevation: float, dist: float, seen: float, distance_scale: float
) -> float:
    """One photosensor input (``kind``: :class:`.enums.SensorInput`), before noise; every one
    but the intensity is multiplied by ``seen`` (0 outside the field of view)."""
    if kind == SensorInput.INTENSITY:
        return intensity
    if kind == SensorInput.BEARING:
        return seen * bearing / wp.pi
    if kind == SensorInput.ELEVATION:
        return seen * elevation / (0.5 * wp.pi)
    if kind == SensorInput.DISTANCE:
        return seen * dist / distance_scale
    if kind == SensorInput.FORWARD:
        return seen * wp.cos(elevation) * wp.cos(bearing)
    if kind == SensorInput.LEFT:
        return seen * wp.cos(elevation) * wp.sin(bearing)
    return seen * wp.sin(elevation)  # SensorInput.UP


@wp.func
def sense(
    sensor: Sensor,
    episode: Episode,
    plate_q: wp.array2d(dtype=wp.transform),
    origin: wp.array(dtype=wp.vec3d),
    fish: int,
    step: int,
    data: BrainData,
) -> int:
    """The photosensor: one input per ``sensor.inputs`` entry into ``data.activations[fish, 0]``
    (noise added, seeded by the fish's seed and ``step``, in the inputs' order) and the distance
    record of ``data``; returns the number of inputs written."""
    eye, heading, left, up, light = eye_and_light(sensor, episode, plate_q, origin, fish, step)
    intensity, bearing, elevation, dist = photosensor(
        eye, heading, left, up, light, sensor.field_of_view, sensor.falloff
    )
    data.distance[fish] = dist
    data.min_distance[fish] = wp.min(data.min_distance[fish], dist)
    data.distance_sum[fish] = data.distance_sum[fish] + dist
    seen = wp.where(intensity > 0.0, 1.0, 0.0)
    noise = sensor.noise
    rng = wp.rand_init(episode.seed[fish], step * 64)
    n = sensor.inputs.shape[0]
    for i in range(n):
        value = sensor_input(sensor.inputs[i], intensity, bearing, elevation, dist, seen, sensor.distance_scale)
        data.activations[fish, 0, i] = value + noise * wp.randn(rng)
    return n


@wp.func
def shifted(X: wp.transform, off: wp.vec3) -> wp.transform:
    """The pose ``X`` with its translation moved by ``off``."""
    return wp.transform(wp.transform_get_translation(X) + off, wp.transform_get_rotation(X))


@wp.func
def eye_of(sensor: Sensor, plate_q: wp.array2d(dtype=wp.transform), fish: int, off: wp.vec3):
    """(eye, heading, left) of ``fish``, its positions moved by ``off`` (m)."""
    nose, heading, left, up = head_frame(
        shifted(plate_q[fish, sensor.head_left], off),
        shifted(plate_q[fish, sensor.head_right], off),
        sensor.head_half_length,
    )
    return nose - heading * sensor.eye_offset, heading, left


@wp.func
def tank_senses(
    m: FishModel,
    sensor: Sensor,
    tank: Tank,
    plate_q: wp.array2d(dtype=wp.transform),
    origin: wp.array(dtype=wp.vec3d),
    fish: int,
    k0: int,
    data: BrainData,
) -> int:
    """The neighbour and range inputs from ``data.activations[fish, 0, k0]`` on (noise-free):
    per sector (``sensor.neighbours``; sector 0 centred ahead, counter-clockwise) the nearest
    other fish of the tank, eye to eye: its distance / (neighbour_range body lengths) (1: none
    in range) and its heading relative to this fish's / pi (0: none); then per range ray
    (``sensor.rays``, horizontal, evenly over ``ray_spread`` from right to left about the heading)
    the distance to the first wall, obstacle or plate of another fish / ``ray_range`` (1: none
    in range). Returns the next input index."""
    n_sec = sensor.neighbours
    n_ray = sensor.rays
    if n_sec == 0 and n_ray == 0:
        return k0
    eye, heading, left = eye_of(sensor, plate_q, fish, wp.vec3(0.0))
    first = (fish / tank.fish) * tank.fish
    for s in range(n_sec):
        data.activations[fish, 0, k0 + 2 * s] = 1.0
        data.activations[fish, 0, k0 + 2 * s + 1] = 0.0
    if n_sec > 0:
        reach = sensor.neighbour_range * sensor.body_length
        width = 2.0 * wp.pi / float(n_sec)
        for j in range(tank.fish):
            other = first + j
            if other == fish:
                continue
            eye_j, heading_j, left_j = eye_of(sensor, plate_q, other, wp.vec3(origin[other] - origin[fish]))
            d = eye_j - eye
            dist = wp.length(d)
            if dist >= reach:
                continue
            bearing = wp.atan2(wp.dot(d, left), wp.dot(d, heading))
            sector = int(wp.floor((bearing + 0.5 * width) / width))
            sector = ((sector % n_sec) + n_sec) % n_sec
            slot = k0 + 2 * sector
            if dist / reach < data.activations[fish, 0, slot]:
                data.activations[fish, 0, slot] = dist / reach
                rel = wp.atan2(wp.dot(heading_j, left), wp.dot(heading_j, heading))
                data.activations[fish, 0, slot + 1] = rel / wp.pi
    k = k0 + 2 * n_sec
    if n_ray > 0:
        flat = wp.normalize(wp.vec3(heading[0], heading[1], 0.0))
        side = wp.vec3(-flat[1], flat[0], 0.0)
        to_tank = wp.vec3(origin[fish] - tank.centre)
        tank_id = fish / tank.fish
        for r in range(n_ray):
            angle = wp.float32(0.0)
            if n_ray > 1:
                angle = -0.5 * sensor.ray_spread + sensor.ray_spread * float(r) / float(n_ray - 1)
            d = flat * wp.cos(angle) + side * wp.sin(angle)
            t = ray_world(tank, tank_id, eye + to_tank, d, sensor.ray_range)
            for j in range(tank.fish):
                other = first + j
                if other == fish:
                    continue
                off = wp.vec3(origin[other] - origin[fish])
                # every plate of a fish lies within fish_reach of its first plate's centre: a fish
                # farther than that beyond the nearest hit cannot be hit first
                gap = wp.length(wp.transform_get_translation(plate_q[other, 0]) + off - eye)
                if gap - sensor.fish_reach >= t:
                    continue
                for b in range(m.plate_mass.shape[0]):
                    t = ray_plate(eye, d, shifted(plate_q[other, b], off), m.plate_half_extent[b], t)
            data.activations[fish, 0, k + r] = t / sensor.ray_range
    return k + n_ray


@wp.func
def proprioception_inputs(
    m: FishModel, net: Network, plate_q: wp.array2d(dtype=wp.transform), fish: int, k0: int, data: BrainData
) -> int:
    """The own-body inputs from ``data.activations[fish, 0, k0]`` on: 2 x each hinge angle
    (rad), or each muscle's strain / alpha, or none (``net.proprioception``); returns the next
    input index."""
    k = k0
    if net.proprioception == Proprioception.HINGES:
        for j in range(m.joint_type.shape[0]):
            if m.joint_type[j] == JointType.HINGE:
                qp = wp.transform_get_rotation(plate_q[fish, m.joint_parent[j]])
                qc = wp.transform_get_rotation(plate_q[fish, m.joint_child[j]])
                data.activations[fish, 0, k] = 2.0 * hinge_angle(qp, qc, m.joint_angle_sin[j], m.joint_angle_cos[j])
                k += 1
    if net.proprioception == Proprioception.MUSCLES:
        for mu in range(m.muscle_natural_length.shape[0]):
            pa = wp.transform_point(plate_q[fish, m.muscle_plate_a[mu]], m.muscle_anchor_a[mu])
            pb = wp.transform_point(plate_q[fish, m.muscle_plate_b[mu]], m.muscle_anchor_b[mu])
            strain = wp.length(pb - pa) / m.muscle_natural_length[mu] - 1.0
            data.activations[fish, 0, k] = strain / wp.max(net.amplitude, 1.0e-6)
            k += 1
    return k


@wp.func
def clock_inputs(net: Network, g: int, step: int, control_dt: float, fish: int, k: int, data: BrainData):
    """sin and cos of the clock phase 2 pi f t (genome ``g``'s frequency, ``t`` = ``step``
    control periods) into ``data.activations[fish, 0, k:k + 2]``; nothing without a clock."""
    if net.clock_gene >= 0:
        s = 1.0 / (1.0 + wp.exp(-net.genomes[g, net.clock_gene]))
        f = net.clock_lo + (net.clock_hi - net.clock_lo) * s
        phase = 2.0 * wp.pi * f * float(step) * control_dt
        data.activations[fish, 0, k] = wp.sin(phase)
        data.activations[fish, 0, k + 1] = wp.cos(phase)


@wp.func
def modulation_inputs(net: Network, n_senses: int, k: int, fish: int, data: BrainData):
    """With ``net.modulation``: every sense input (the photosensor's and the tank's,
    ``data.activations[fish, 0, 0:n_senses]``) times sin and times cos of the clock (at ``k``,
    ``k + 1``), into ``k + 2`` on, input by input."""
    if net.modulation != 0 and net.clock_gene >= 0:
        for i in range(n_senses):
            x = data.activations[fish, 0, i]
            data.activations[fish, 0, k + 2 + 2 * i] = x * data.activations[fish, 0, k]
            data.activations[fish, 0, k + 3 + 2 * i] = x * data.activations[fish, 0, k + 1]


@wp.func
def dense_layers(net: Network, g: int, fish: int, data: BrainData) -> int:
    """Genome ``g``'s layers on the inputs in ``data.activations[fish, 0]``: layer ``l`` writes
    row ``1 + l % 2`` (the rows ping-pong), the first hidden layer also reads and then replaces
    the Elman context. Returns the row that holds the outputs."""
    n_layers = net.layer_sizes.shape[0] - 1
    for layer in range(n_layers):
        n_in = net.layer_sizes[layer]
        n_out = net.layer_sizes[layer + 1]
        w0 = net.layer_offsets[layer]
        b0 = w0 + n_out * n_in
        src = wp.int32(0)
        if layer > 0:
            src = 1 + (layer + 1) % 2
        dst = 1 + layer % 2
        for o in range(n_out):
            acc = net.genomes[g, b0 + o]
            for i in range(n_in):
                acc += net.genomes[g, w0 + o * n_in + i] * data.activations[fish, src, i]
            if layer == 0 and net.recurrent_offset >= 0:
                for r in range(n_out):
                    acc += net.genomes[g, net.recurrent_offset + o * n_out + r] * data.context[fish, r]
            if layer == n_layers - 1:
                acc = wp.tanh(acc)
            else:
                acc = activate(acc, net.activation)
            data.activations[fish, dst, o] = acc
        if layer == 0 and net.recurrent_offset >= 0:
            for o in range(n_out):
                data.context[fish, o] = data.activations[fish, dst, o]
    return 1 + (n_layers - 1) % 2


@wp.func
def muscle_outputs(
    m: FishModel, net: Network, fish: int, row: int, data: BrainData, muscle_rest_length: wp.array2d(dtype=float)
):
    """Rest length of each muscle from its pair's output ``u`` in ``data.activations[fish, row]``:
    L0 (1 + alpha sign u) (m)."""
    for mu in range(m.muscle_natural_length.shape[0]):
        u = data.activations[fish, row, m.muscle_pair[mu]]
        muscle_rest_length[fish, mu] = m.muscle_natural_length[mu] * (1.0 + net.amplitude * m.muscle_sign[mu] * u)


@wp.kernel
def brain_control(
    # model in
    m: FishModel,
    net: Network,
    sensor: Sensor,
    tank: Tank,
    # data in
    episode: Episode,
    # state in
    plate_q: wp.array2d(dtype=wp.transform),
    origin: wp.array(dtype=wp.vec3d),
    # data in / out
    data: BrainData,
    # control out
    muscle_rest_length: wp.array2d(dtype=float),
):
    fish = wp.tid()
    if state_is_bad(plate_q, fish):
        data.unstable[fish] = 1
    if data.unstable[fish] != 0:
        for mu in range(m.muscle_natural_length.shape[0]):
            muscle_rest_length[fish, mu] = m.muscle_natural_length[mu]
        return

    g = fish / net.trials
    step = episode.control_step[0]
    n_sensor = sense(sensor, episode, plate_q, origin, fish, step, data)
    n_senses = tank_senses(m, sensor, tank, plate_q, origin, fish, n_sensor, data)
    k = proprioception_inputs(m, net, plate_q, fish, n_senses, data)
    clock_inputs(net, g, step, episode.control_dt, fish, k, data)
    modulation_inputs(net, n_senses, k, fish, data)
    row = dense_layers(net, g, fish, data)
    muscle_outputs(m, net, fish, row, data, muscle_rest_length)


@wp.kernel
def episode_contacts(
    # data in / out: the solver's contact records since the last control step (cleared here)
    contact_depth: wp.array(dtype=float),
    fish_contact: wp.array(dtype=int),
    # episode records in / out
    touching: wp.array(dtype=int),
    collisions: wp.array(dtype=int),
    contact_steps: wp.array(dtype=int),
    fish_touches: wp.array(dtype=int),
    deepest: wp.array(dtype=float),
):
    """Once per control period, after its substeps (threads ``fish_id``): ``contact_steps``
    counts the periods in which the fish's plates overlapped a wall or an obstacle
    (``contact_depth`` > 0), ``collisions`` those of them after a period without (``touching``:
    the last period's), ``fish_touches`` the periods in which it touched another fish;
    ``deepest`` keeps the deepest overlap (m). The solver's records then start again."""
    fish = wp.tid()
    depth = contact_depth[fish]
    now = wp.where(depth > 0.0, 1, 0)
    if now == 1 and touching[fish] == 0:
        collisions[fish] = collisions[fish] + 1
    touching[fish] = now
    contact_steps[fish] = contact_steps[fish] + now
    fish_touches[fish] = fish_touches[fish] + wp.where(fish_contact[fish] != 0, 1, 0)
    deepest[fish] = wp.max(deepest[fish], depth)
    contact_depth[fish] = 0.0
    fish_contact[fish] = 0
