"""``predator_step``: a predator in each tank, moved once per control period before the brains
read their senses (threads ``tank_id``).

The predator is a point at the tanks' centre height (m, world, float64). Each control period,
from ``delay`` s into the episode on: if it rests (``rest`` s after each attack) it stays;
else it turns to the fish of its tank whose eye is nearest to it and moves ``speed * dt``
towards that eye (horizontally); once within ``reach`` of it, it attacks: the attack catches
the target with probability ``1 / n``, ``n`` the fish of the tank (the target included) whose
eyes are within ``confusion_radius`` of the target's -- the confusion effect (a predator that
cannot single out one of many prey fails more often; Olson et al. 2013, J R Soc Interface
10:20130305, evolved swarming from it alone). Every attack counts for its target in
``attacks`` and a catch in ``catches``; the fish stays in the tank (it may be caught again),
so the school keeps its size. The random draw comes from the tank's seed and the control step.

Every fish of the tank then sees the predator as its light (``light_start``: the photosensor's
direction and distance inputs point at it).
"""

import warp as wp

from .brain import Sensor, eye_of

wp.set_module_options({"enable_backward": False})


@wp.struct
class Predator:
    """The predators of a batch (model in, data in and out; built by
    :class:`warpfish.predator.DevicePredators`)."""

    fish: int  # fish per tank: fish f swims in tank f / fish
    speed: float  # m/s
    reach: float  # m: the attack distance (predator to the target's eye)
    confusion_radius: float  # m: eye-to-eye distance of the tank mates that confuse an attack
    rest: float  # s after each attack
    delay: float  # s before the first hunt
    height: wp.float64  # m, world: the predator's z (the tanks' centre)
    position: wp.array(dtype=wp.vec3d)  # [tanks] m, world
    resting: wp.array(dtype=float)  # [tanks] s of rest left
    seed: wp.array(dtype=int)  # [tanks] the attack draws' seed
    attacks: wp.array(dtype=int)  # [fish] attacks on each fish
    catches: wp.array(dtype=int)  # [fish] times each fish was caught


@wp.kernel
def predator_step(
    # model in
    sensor: Sensor,
    control_dt: float,
    control_step: wp.array(dtype=int),
    # state in
    plate_q: wp.array2d(dtype=wp.transform),
    origin: wp.array(dtype=wp.vec3d),
    # data in / out
    pred: Predator,
    # out: every fish's light
    light_start: wp.array(dtype=wp.vec3d),
):
    tank = wp.tid()
    first = tank * pred.fish
    p = pred.position[tank]
    t = float(control_step[0]) * control_dt
    if t >= pred.delay:
        if pred.resting[tank] > 0.0:
            pred.resting[tank] = pred.resting[tank] - control_dt
        else:
            target = wp.int32(-1)
            best = wp.float32(1.0e30)
            target_eye = wp.vec3d()
            for j in range(pred.fish):
                f = first + j
                eye, heading, left = eye_of(sensor, plate_q, f, wp.vec3(0.0))
                e = wp.vec3d(eye) + origin[f]
                d = wp.length(wp.vec3(e - p))
                if d < best:
                    best = d
                    target = f
                    target_eye = e
            gap = wp.vec3(target_eye - p)
            gap = wp.vec3(gap[0], gap[1], 0.0)
            flat = wp.length(gap)
            step = pred.speed * control_dt
            if flat > 1.0e-9:
                p = p + wp.vec3d(gap * (wp.min(step, flat) / flat))
            if wp.length(wp.vec3(target_eye - p)) <= pred.reach:
                n = wp.int32(0)
                for j in range(pred.fish):
                    f = first + j
                    eye, heading, left = eye_of(sensor, plate_q, f, wp.vec3(0.0))
                    if wp.length(wp.vec3(wp.vec3d(eye) + origin[f] - target_eye)) <= pred.confusion_radius:
                        n += 1
                rng = wp.rand_init(pred.seed[tank], control_step[0])
                pred.attacks[target] = pred.attacks[target] + 1
                if wp.randf(rng) * float(wp.max(n, 1)) < 1.0:
                    pred.catches[target] = pred.catches[target] + 1
                pred.resting[tank] = pred.rest
            pred.position[tank] = p
    for j in range(pred.fish):
        light_start[first + j] = p
