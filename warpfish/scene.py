"""Scene files: loading, validation and defaults.

A scene is a TOML file of tables (``[body]``, ``[joints]``, ``[muscles]``, ``[water]``,
``[world]``, ``[solver]``, ``[drive]``, ``[sensor]``, ``[brain]``, ``[light]``,
``[evolution]``, ``[gpu]``, ``[fish]``). Every key has a unit, a default (or is required) and a
check; :data:`SCHEMA` is the single source of truth for all three: the typed, frozen section
classes (:data:`SECTIONS`, e.g. ``scene.solver.dt``) are generated from it, and so is the scene
reference in docs/scene.md (``warpfish schema``).

A scene is validated once, when it is made (:func:`load_scene`, :func:`scene_from_dict`,
:meth:`Scene.replace`, :meth:`Scene.override`); the layers downstream take the sections they
need (the water its ``[water]``, the brain its ``[brain]`` and ``[sensor]``, the strategy its
``[evolution]``) and check nothing again.

All quantities are SI (m, kg, s, rad). The paper's millimetres are converted once, in the
scene file itself.

Errors name the file and the field: ``SceneError: scenes/x.toml: [body] plate_density: must
be > 0, got -5.0``.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import os
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field, make_dataclass
from importlib import resources
from pathlib import Path
from typing import Any, ClassVar

from .errors import SceneError
from .kernels.capacity import PLATE_CAPACITY
from .stability import check_springs

__all__ = [
    "SCHEMA",
    "SECTIONS",
    "BodySection",
    "BrainSection",
    "DriveSection",
    "EvolutionSection",
    "Field",
    "REMOVED_KEYS",
    "REMOVED_KEYS_ONE_VALUE",
    "FishSection",
    "TankSection",
    "GpuSection",
    "JointsSection",
    "LightSection",
    "MusclesSection",
    "Scene",
    "SceneError",
    "Section",
    "SensorSection",
    "SolverSection",
    "WaterSection",
    "WorldSection",
    "default_scene_path",
    "load_scene",
    "scene_from_dict",
    "without_removed_keys",
]


class _Required:
    """The default of a key that has none: the scene must give it."""

    def __repr__(self) -> str:
        return "required"


_REQUIRED = _Required()

MAX_ITERATIONS = 16
"""``[solver] iterations``: the most Newton steps of the joint solve per substep. One step
leaves an error of second order in the predict step's drift (0.7 um on the paper's fish at the
default dt, 0.04 um with two); more only help a scene that starts far from closed joints."""
MAX_QUADRATURE = 16
"""``[water] quadrature``: the most Gauss-Legendre points per axis (exact for polynomials of
degree 31; every point is evaluated for every plate at every substep)."""
FITNESS_KINDS = ("final", "closest", "mean", "survival")
"""``[evolution] fitness``: the distance a trial is scored by (see :mod:`warpfish.evaluate`)."""
SENSOR_INPUTS = ("intensity", "bearing", "elevation", "distance", "forward", "left", "up")
"""``[sensor] inputs``: the names of :class:`warpfish.kernels.enums.SensorInput`."""
FLOAT32_MAX = 3.4028234663852886e38
FLOAT32_TINY = 1.1754943508222875e-38
"""The range of float32, in which the kernels compute: every float key is refused outside
0 and ``FLOAT32_TINY .. FLOAT32_MAX`` in magnitude (it would become infinite or a denormal)."""
MAX_POSITION = 1.0e7
"""m: the farthest from the world origin a fish or a light may be placed. Each fish is
simulated in its own frame with a float64 origin, which resolves 2 nm at 1e7 m (the same bits
at 1,000 km as at the origin, ``tests/test_frame.py``); beyond it the world poses lose
sub-micrometre detail and the float32 light distance, which the fitness measures, resolves
less than a metre."""
MIN_LIGHT_DISTANCE = 1.0e-3
"""m: the nearest a light may start to the eye. The fitness is the progress towards it as a
fraction of the start distance, and a light within reach of the eye's float32 resolution
leaves nothing to measure (at 0, a division by zero)."""
MAX_SCENE_BYTES = 16 * 2**20
"""The largest scene file read (16 MiB: the shipped scenes are 5 KB; a list of fixed lights
of a million points would still fit)."""
MAX_TANK_FISH = 256
"""The most fish one tank holds (``[tank] fish``): each fish tests every other fish of its
tank for contact at every substep, so a tank's cost grows with the square of its fish."""
TANK_WALLS = ("none", "box", "cylinder")
"""``[tank] walls``: the names of :class:`warpfish.kernels.enums.TankWalls`."""
MAX_OBSTACLES = 8
"""The most posts ``[tank] obstacles`` draws between the eye and the light in one trial."""
MIN_CONTACT_DAMPING = 0.05
"""``[tank] contact_damping``'s least damping ratio: an undamped contact spring, stepped
explicitly, gains 0.5-0.8 % of the energy of a head-on collision of two fish in air
(``tests/test_tank.py``); at 0.05 the collision loses 15 % of it."""
MAX_SENSE_DIRECTIONS = 32
"""The most neighbour sectors and the most range rays (``[sensor] neighbours`` / ``rays``)."""
MAX_CLOCK_STEPS = 2**24
"""The most steps a device clock may count in one run: the drive's (substeps) and the brain's
(control periods) time is ``float(step) * dt`` in float32, which tells every step from the
next up to 2^24 steps (8,389 s of substeps at 0.5 ms, 3.9 days of control steps at 50 Hz)."""


@dataclass(frozen=True)
class Field:
    """One scene key: its type, default (or required), unit, check and description."""

    kind: str  # "float", "int", "bool", "str", "strs", "floats", "ints", "vec3", "vec3s" / "vec4s" (lists of them)
    default: Any
    unit: str
    doc: str
    check: Callable[[Any], str | None] | None = None
    length: int | None = None  # for lists of fixed length
    choices: tuple[str, ...] | None = None
    allow_empty: bool = False  # for lists

    @property
    def required(self) -> bool:
        return self.default is _REQUIRED


def _pos(v: Any) -> str | None:
    vals = v if isinstance(v, list) else [v]
    return None if all(x > 0 for x in vals) else "must be > 0"


def _nonneg(v: Any) -> str | None:
    vals = v if isinstance(v, list) else [v]
    return None if all(x >= 0 for x in vals) else "must be >= 0"


def _unit_interval(v: Any) -> str | None:
    return None if 0.0 <= v < 1.0 else "must be in [0, 1)"


def _at_least_one(v: Any) -> str | None:
    vals = v if isinstance(v, list) else [v]
    return None if all(x >= 1 for x in vals) else "must be >= 1"


def _at_least_two(v: Any) -> str | None:
    return None if v >= 2 else "must be >= 2"


def _iterations(v: Any) -> str | None:
    if v < 1:
        return "must be >= 1"
    return None if v <= MAX_ITERATIONS else f"must be <= {MAX_ITERATIONS} (more steps no longer close the joints)"


def _quadrature(v: Any) -> str | None:
    return None if all(1 <= x <= MAX_QUADRATURE for x in v) else f"each must be in 1..{MAX_QUADRATURE}"


MAX_GENE_SCALE = 1.0e30
"""The largest spread of genes a strategy may draw with (``init_scale``, ``sigma``,
``mutation_scale``): genomes are float32 network weights, and CMA-ES (the cmaes library)
refuses any mean or sample beyond 1e32."""


def _gene_scale(check: Callable[[Any], str | None]) -> Callable[[Any], str | None]:
    def rule(v: Any) -> str | None:
        if v > MAX_GENE_SCALE:
            return f"must be at most {MAX_GENE_SCALE:g} (genomes are float32 weights; CMA-ES refuses genes beyond 1e32)"
        return check(v)

    return rule


def _seed(v: Any) -> str | None:
    return None if 0 <= v < 2**63 else "must be in 0..2^63-1"


def _tank_fish(v: Any) -> str | None:
    return None if 1 <= v <= MAX_TANK_FISH else f"must be in 1..{MAX_TANK_FISH}"


def _tank_size(v: Any) -> str | None:
    return None if all(x > 0 for x in v) else f"every extent must be > 0 m, got {list(v)}"


def _fraction(v: Any) -> str | None:
    return None if all(0.0 < x < 1.0 for x in v) else f"every value must be in (0, 1), got {list(v)}"


def _tank_region(v: Any) -> str | None:
    return None if all(x >= 0 for x in v) else f"every extent must be >= 0 m, got {list(v)}"


def _contact_damping(v: Any) -> str | None:
    if MIN_CONTACT_DAMPING <= v < 1.0:
        return None
    return (f"must be in [{MIN_CONTACT_DAMPING:g}, 1): an undamped contact's explicit step gains energy (0.5-0.8 % a "
            f"head-on collision of two fish at zeta 0; at {MIN_CONTACT_DAMPING:g} it loses 15 %)")  # fmt: skip


def _directions(v: Any) -> str | None:
    return None if 0 <= v <= MAX_SENSE_DIRECTIONS else f"must be in 0..{MAX_SENSE_DIRECTIONS}"


SCHEMA: dict[str, dict[str, Field]] = {
    "body": {
        "plate_widths": Field(
            "floats",
            _REQUIRED,
            "m",
            "length of each plate along the body surface, head to tail (one side; the other side mirrors it; "
            "2 to 8 plates, the solver's capacity)",
            _pos,
        ),
        "plate_height": Field("float", 0.100, "m", "plate extent along the hinge (dorso-ventral) axis", _pos),
        "plate_thickness": Field("float", 0.005, "m", "plate thickness (normal to the plate)", _pos),
        "plate_density": Field("float", 1000.0, "kg/m^3", "plate material density", _pos),
        "plate_meshes": Field(
            "strs",
            [],
            "-",
            "optional mesh file per plate (L1..Ln, R1..Rn; '' = the box), in metres in the plate frame "
            "(x along the plate, y its normal, z its height), relative to the scene file; mass properties "
            "and the USD export use the mesh, the drag its box",
            allow_empty=True,
        ),
        "head_half_width": Field(
            "float",
            0.014,
            "m",
            "half-width h1 of the outline at the first hinge; the muscle natural lengths fix all the others",
            _pos,
        ),
    },
    "joints": {
        "hinge_stiffness": Field("float", 0.005, "N m/rad", "elastic stiffness of each of the 10 hinges", _nonneg),
        "hinge_damping": Field("float", 5e-5, "N m s/rad", "viscous damping of each hinge", _nonneg),
    },
    "muscles": {
        "pair_plates": Field(
            "ints", [1, 2, 3, 4], "-", "0-based plate index (per side) of each muscle pair, head to tail", _nonneg
        ),
        "natural_lengths": Field(
            "floats", _REQUIRED, "m", "natural length of both crossed springs of each pair (straight pose)", _pos
        ),
        "stiffness": Field("float", 100.0, "N/m", "spring constant of every muscle", _nonneg),
        "damping": Field("float", 0.1, "N s/m", "damping coefficient of every muscle", _nonneg),
    },
    "water": {
        "enabled": Field("bool", True, "-", "false: no buoyancy, no drag (the paper's in-air experiment)"),
        "density": Field("float", 1000.0, "kg/m^3", "water density rho", _pos),
        "drag_coefficient": Field(
            "float", 1.98, "-", "pressure-drag coefficient C_D of a plate moving normal to itself", _nonneg
        ),
        "friction_coefficient": Field(
            "float",
            0.02,
            "-",
            "skin-friction coefficient C_f on the wetted area (both faces), tangential motion",
            _nonneg,
        ),
        "current": Field("vec3", [0.0, 0.0, 0.0], "m/s", "uniform water velocity (world frame)"),
        "added_mass": Field(
            "bool",
            False,
            "-",
            "true: every plate carries the water it accelerates along its normal, m_a = C_a rho pi (h/2)^2 L "
            "(and the matching added moments of inertia), integrated implicitly as part of its mass",
        ),
        "added_mass_coefficient": Field(
            "float", 1.0, "-", "C_a, scales the strip-theory added mass of every plate", _nonneg
        ),
        "quadrature": Field(
            "ints",
            [4, 2],
            "-",
            f"Gauss-Legendre points along the plate length and along its height for the pressure drag "
            f"(1..{MAX_QUADRATURE} each)",
            _quadrature,
            length=2,
        ),
    },
    "world": {
        "gravity": Field("vec3", [0.0, 0.0, -9.81], "m/s^2", "gravitational acceleration (Z up)"),
    },
    "solver": {
        "dt": Field(
            "float",
            0.0005,
            "s",
            "physics substep (loads, predict, one joint solve per dt); refused where the muscles' and hinges' "
            "explicit step would be unstable (warpfish.stability: 4.1 ms for the paper's fish)",
            _pos,
        ),
        "iterations": Field(
            "int",
            1,
            "-",
            f"Newton steps of the direct joint solve per substep (1..{MAX_ITERATIONS}); one closes the joints "
            "to ~1 um at the default dt",
            _iterations,
        ),
    },
    "drive": {
        "waveform": Field(
            "str", "square", "-", "open-loop muscle drive: square (the paper's) or sine", choices=("square", "sine")
        ),
        "frequency": Field(
            "float", 2.0, "Hz", "drive (tail-beat) frequency, below 1 / (2 dt) (the substeps' Nyquist frequency)", _pos
        ),
        "amplitude": Field(
            "float",
            0.1,
            "-",
            "alpha: rest length of a-b is L0 (1 + alpha u), of c-d is L0 (1 - alpha u), u in [-1, 1]",
            _unit_interval,
        ),
        "phase_lag": Field(
            "float", 0.0, "rad", "phase lag between successive muscle pairs; 0 = synchronous, > 0 head-to-tail wave"
        ),
    },
    "sensor": {
        "eye_offset": Field(
            "float", 0.02, "m", "photosensor position: this far behind the nose along the heading", _nonneg
        ),
        "distance_scale": Field("float", 1.0, "m", "the distance input is distance / distance_scale", _pos),
        "falloff": Field(
            "float", 0.0, "m", "intensity 1 / (1 + (d / falloff)^2); 0: intensity 1 whenever the light is seen", _nonneg
        ),
        "field_of_view": Field(
            "float",
            6.2832,
            "rad",
            "full angle of the cone about the heading that the eye sees; outside: inputs 0",
            _pos,
        ),
        "noise": Field("float", 0.0, "-", "standard deviation of Gaussian noise added to each sensor input", _nonneg),
        "neighbours": Field(
            "int",
            0,
            "-",
            "K sectors round the body (sector 0 ahead, counter-clockwise): per sector the nearest other fish of the "
            "tank, two inputs: its distance in body lengths / neighbour_range (1: none within range) and its "
            "heading relative to this fish / pi (0: none); 0 = no neighbour sense",
            _directions,
        ),
        "neighbour_range": Field(
            "float", 2.0, "body lengths", "how far the neighbour sense reaches (eye to the other fish's eye)", _pos
        ),
        "rays": Field(
            "int",
            0,
            "-",
            "K range rays from the eye in the horizontal plane, spread evenly over ray_spread about the heading "
            "(one ray: straight ahead): per ray the distance to the first wall, obstacle or other fish's body hit, "
            "/ ray_range (1: nothing within range); 0 = no range sense",
            _directions,
        ),
        "ray_range": Field("float", 1.0, "m", "how far the range rays reach", _pos),
        "ray_spread": Field("float", 3.1416, "rad", "full angle of the fan of range rays", _nonneg),
        "inputs": Field(
            "strs",
            ["intensity", "bearing", "elevation", "distance"],
            "-",
            "what the eye gives the network, one input each, in this order: intensity, bearing (/ pi, + left), "
            "elevation (/ (pi/2)), the light direction's unit vector in the head frame as forward, left, up "
            "(continuous all round, where the bearing jumps behind the fish), distance (/ distance_scale)",
            choices=SENSOR_INPUTS,
        ),
    },
    "brain": {
        "hidden": Field(
            "ints",
            [12],
            "-",
            "neurons of each hidden layer ([] = inputs straight to outputs)",
            _at_least_one,
            allow_empty=True,
        ),
        "activation": Field("str", "tanh", "-", "hidden activation", choices=("tanh", "relu")),
        "recurrence": Field(
            "str",
            "none",
            "-",
            "none, or elman: the first hidden layer also sees its last output",
            choices=("none", "elman"),
        ),
        "proprioception": Field(
            "str",
            "hinges",
            "-",
            "own-body inputs: hinge angles (10), muscle strains (8), none",
            choices=("hinges", "muscles", "none"),
        ),
        "clock": Field("bool", True, "-", "inputs sin and cos of 2 pi f t, f an evolvable frequency"),
        "modulation": Field(
            "bool",
            False,
            "-",
            "also every photosensor input times sin and times cos of the clock (needs the clock): the eye sets "
            "the gait's amplitude and phase (swim forward or backward, turn on the spot), not only its mean",
        ),
        "clock_frequency": Field(
            "floats",
            [0.5, 4.0],
            "Hz",
            "range of the evolvable clock frequency (low < high < control_rate / 2)",
            _pos,
            length=2,
        ),
        "control_rate": Field(
            "float", 50.0, "Hz", "network evaluations per second (between physics substeps; at most 1 / dt)", _pos
        ),
        "amplitude": Field(
            "float", 0.2, "-", "alpha: rest lengths L0 (1 +- alpha u), u the network output", _unit_interval
        ),
    },
    "light": {
        "distance": Field(
            "floats",
            [0.5, 0.8],
            "m",
            "range (low <= high) of the light's distance from the eye at the start, at least 1 mm",
            _pos,
            length=2,
        ),
        "bearing": Field(
            "float", 1.5708, "rad", "lights are drawn within +- this bearing of the start heading", _nonneg
        ),
        "depth": Field("float", 0.0, "m", "lights are drawn within +- this height of the eye", _nonneg),
        "positions": Field(
            "vec3s",
            [],
            "m",
            "fixed lights (relative to the eye at the start, fish frame); if given, trials draw from these instead",
            allow_empty=True,
        ),
        "mirror": Field(
            "bool",
            True,
            "-",
            "trials in mirrored pairs (bearing b and -b), so that steering to one "
            "side only cannot score; needs an even number of trials (one trial is not mirrored)",
        ),
        "held_out": Field("int", 20, "-", "held-out lights for the champion's success rate", _at_least_one),
        "speed": Field(
            "float",
            0.0,
            "m/s",
            "the light moves at this speed along the horizontal perpendicular to the eye's start line of sight, "
            "away from the start heading (mirrored lights mirror it); 0 = a still light",
            _nonneg,
        ),
        "turn_rate": Field(
            "float",
            0.0,
            "rad/s",
            "a moving light's path turns: arcs of turn_interval s, each at a turn rate drawn U(-turn_rate, "
            "turn_rate) (seeded per light; a mirrored light turns mirrored); 0 = a straight line",
            _nonneg,
        ),
        "turn_interval": Field("float", 1.0, "s", "duration of each arc of a turning light's path", _pos),
    },
    "evolution": {
        "strategy": Field(
            "str",
            "ga",
            "-",
            "ga, openai_es or cma_es (CMA-ES, from the cmaes library)",
            choices=("ga", "openai_es", "cma_es"),
        ),
        "population": Field("int", 48, "-", "genomes per generation (at least 2; even for openai_es)", _at_least_two),
        "generations": Field("int", 30, "-", "generations to run", _at_least_one),
        "trials": Field(
            "int", 2, "-", "episodes per genome, each with its own light (drawn per generation)", _at_least_one
        ),
        "episode_seconds": Field("float", 5.0, "s", "simulated time per episode", _pos),
        "fitness": Field(
            "str",
            "final",
            "-",
            "per trial: final (d0 - d(T)) / d0, closest (d0 - min d) / d0, or mean (d0 - mean d) / d0, "
            "d the eye-to-light distance; survival: 1 - the times a fish was caught by the [predator] (tanks of "
            "several fish sharing the genome)",
            choices=FITNESS_KINDS,
        ),
        "contact_penalty": Field(
            "float",
            0.0,
            "-",
            "in tanks: each trial's fitness less this times the share of the episode the fish touched a wall or a "
            "post (0: collisions cost nothing)",
            _nonneg,
        ),
        "seed": Field("int", 0, "-", "seed of every random stream of the run (0..2^63-1)", _seed),
        "workers": Field(
            "int",
            0,
            "-",
            "evaluation workers (--workers overrides it); 0 = one per CPU core on CPU, one per GPU on CUDA",
            _nonneg,
        ),
        "islands": Field(
            "int",
            1,
            "-",
            "GA sub-populations (island model); must divide the population; 1 = one population",
            _at_least_one,
        ),
        "migration_interval": Field("int", 10, "-", "islands: generations between migrations", _at_least_one),
        "migrants": Field("int", 2, "-", "islands: best genomes each island sends to the next (ring)", _nonneg),
        "elite_fraction": Field(
            "float", 0.015625, "-", "GA: share of the population copied unchanged (at least 2 genomes)", _unit_interval
        ),
        "tournament": Field("int", 5, "-", "GA: tournament size", _at_least_one),
        "crossover": Field("str", "blx", "-", "GA: uniform or blx (BLX-alpha)", choices=("uniform", "blx")),
        "crossover_rate": Field("float", 0.5, "-", "GA: probability that a child is a crossover", _unit_interval),
        "blx_alpha": Field("float", 0.5, "-", "GA: BLX-alpha extension", _nonneg),
        "mutation_rate": Field("float", 0.1, "-", "GA: per-gene mutation probability", _nonneg),
        "mutation_scale": Field("float", 0.1, "-", "GA: standard deviation of a mutation", _gene_scale(_nonneg)),
        "init_scale": Field(
            "float", 0.5, "-", "standard deviation of the initial genomes (ES: of the mean)", _gene_scale(_nonneg)
        ),
        "sigma": Field(
            "float", 0.1, "-", "ES: perturbation standard deviation; CMA-ES: initial step size", _gene_scale(_pos)
        ),
        "separable": Field("bool", False, "-", "CMA-ES: diagonal covariance (sep-CMA-ES), for large genomes"),
        "learning_rate": Field("float", 0.03, "-", "ES: Adam step size", _pos),
        "weight_decay": Field("float", 0.005, "-", "ES: L2 decay of the mean", _nonneg),
    },
    "gpu": {
        "population": Field(
            "int", 1024, "-", "genomes per generation when the evolution runs on a GPU (0 = as [evolution])", _nonneg
        ),
        "trials": Field("int", 16, "-", "episodes per genome on a GPU (0 = as [evolution])", _nonneg),
        "generations": Field("int", 0, "-", "generations on a GPU (0 = as [evolution])", _nonneg),
    },
    "tank": {
        "fish": Field(
            "int",
            1,
            "-",
            f"fish per tank (1..{MAX_TANK_FISH}); fish f of a batch swims in tank f // fish, and tanks never "
            "interact (each is a world of its own, in the same coordinates)",
            _tank_fish,
        ),
        "tanks": Field(
            "int",
            1,
            "-",
            "tanks in the batch that warpfish simulate runs (its --fish overrides tanks x fish)",
            _at_least_one,
        ),
        "walls": Field(
            "str",
            "none",
            "-",
            "none, box (the inner faces of a box of size) or cylinder (a vertical cylinder of diameter size[0] "
            "and height size[2], floor and ceiling included)",
            choices=TANK_WALLS,
        ),
        "centre": Field("vec3", [0.0, 0.0, -1.0], "m", "the tank's centre (world frame)"),
        "size": Field(
            "vec3",
            [2.0, 2.0, 0.5],
            "m",
            "inner extents of the box along X, Y, Z (a cylinder: size[0] = size[1] its diameter, size[2] its "
            "height); also the height that the vertical obstacles span",
            _tank_size,
        ),
        "cylinders": Field(
            "vec3s",
            [],
            "m",
            "fixed vertical cylinders (posts) as [x, y, radius], x and y relative to the centre, spanning the "
            "tank's height",
            allow_empty=True,
        ),
        "spheres": Field(
            "vec4s",
            [],
            "m",
            "fixed spheres as [x, y, z, radius] relative to the centre",
            allow_empty=True,
        ),
        "random_cylinders": Field(
            "int", 0, "-", "more posts drawn per tank from the seed, inside the fish's region", _nonneg
        ),
        "random_radius": Field(
            "floats", [0.03, 0.08], "m", "radius range (low <= high) of the drawn posts", _pos, length=2
        ),
        "obstacles": Field(
            "ints",
            [0, 0],
            "-",
            "an evolution's posts between the eye and the light: each trial draws low..high of them (inclusive), "
            f"placed across the straight line from the eye to that trial's light (at most {MAX_OBSTACLES})",
            _nonneg,
            length=2,
        ),
        "obstacle_radius": Field(
            "floats",
            [0.06, 0.1],
            "m",
            "radius range (low <= high) of the posts between the eye and the light",
            _pos,
            length=2,
        ),
        "obstacle_span": Field(
            "floats",
            [0.35, 0.65],
            "-",
            "where along the eye-to-light line (fractions of its length, low <= high) the posts' axes lie; the first "
            "post sits on the line, the others within one body length of it",
            _fraction,
            length=2,
        ),
        "region": Field(
            "vec3",
            [1.0, 1.0, 0.0],
            "m",
            "extents of the box about the centre in which the fish start (their body centres, drawn from the "
            "seed, at least one body length apart and clear of every obstacle and wall)",
            _tank_region,
        ),
        "heading_spread": Field(
            "float",
            6.2832,
            "rad",
            "start headings are drawn within [fish] heading +- heading_spread / 2 (6.2832: any heading)",
            _nonneg,
        ),
        "seed": Field(
            "int", 0, "-", "seed of the fish placement and the drawn posts (tank k: stream (seed, k))", _seed
        ),
        "contact": Field(
            "bool",
            True,
            "-",
            "plates of different fish of a tank push each other apart (walls and obstacles always do)",
        ),
        "contact_frequency": Field(
            "float",
            150.0,
            "Hz",
            "f_c: a contact point of a plate of mass m is a spring of stiffness m (2 pi f_c)^2 (of a fish pair: the "
            "reduced mass); below 1 / (2 pi dt) (the explicit step's limit)",
            _pos,
        ),
        "contact_damping": Field(
            "float",
            0.5,
            "-",
            f"damping ratio zeta of the contact spring, {MIN_CONTACT_DAMPING:g} <= zeta < 1 (below, the explicit "
            "step of an undamped contact gains energy); the contact only pushes",
            _contact_damping,
        ),
    },
    "predator": {
        "enabled": Field(
            "bool",
            False,
            "-",
            "a predator in every tank of an evolution (fitness survival): it swims at the fish nearest to it and "
            "attacks when within reach; an attack catches its target with probability 1 / n, n the target's tank "
            "mates within confusion_radius of it (itself included): the confusion effect",
        ),
        "speed": Field(
            "float", 0.3, "m/s", "how fast the predator swims (horizontally, at the tank's centre height)", _pos
        ),
        "reach": Field("float", 0.1, "m", "the predator attacks when the eye of its target is this close", _pos),
        "confusion_radius": Field(
            "float", 0.3, "m", "fish whose eyes are this close to the target's (eye to eye) confuse the attack", _pos
        ),
        "rest": Field("float", 1.0, "s", "after each attack the predator stays where it is this long", _nonneg),
        "delay": Field("float", 2.0, "s", "the predator starts to hunt this long into the episode", _nonneg),
    },
    "fish": {
        "position": Field(
            "vec3", [0.0, 0.0, -1.0], "m", "nose position of fish 0 at rest (world frame), within 1e7 m of the origin"
        ),
        "heading": Field("float", 0.0, "rad", "yaw of the body axis (nose direction) about +Z, 0 = +X"),
        "spacing": Field(
            "float",
            0.5,
            "m",
            "distance along +Y between successive fish of a batch (each fish is simulated in its own frame: "
            "the distance changes no result)",
            _nonneg,
        ),
    },
}


TABLE_CHECKS: dict[str, Callable[[Any], tuple[str, str] | None]] = {}
"""Rules between the keys of one table: ``TABLE_CHECKS[table](section)`` returns (key,
message) of the first rule broken, or None; run whenever a section is made. Rules across tables
are :func:`_cross_checks`."""


def _brain_rules(b: Any) -> tuple[str, str] | None:
    if b.recurrence == "elman" and not b.hidden:
        return "recurrence", "elman recurrence needs at least one hidden layer"
    if b.modulation and not b.clock:
        return "modulation", "modulates the clock: needs clock = true"
    lo, hi = b.clock_frequency
    if not lo < hi:
        return "clock_frequency", f"needs low < high, got {list(b.clock_frequency)}"
    return None


def _evolution_rules(e: Any) -> tuple[str, str] | None:
    if e.strategy == "openai_es" and e.population % 2:
        return "population", "openai_es needs an even population"
    if e.islands > 1:
        if e.strategy != "ga":
            return "islands", 'the island model runs GA islands; set strategy = "ga"'
        if e.population % e.islands:
            return "islands", f"{e.islands} islands must divide the population"
        if e.migrants >= e.population // e.islands:
            return "migrants", "must be smaller than an island's population"
    return None


_TOO_FAR = f"beyond {MAX_POSITION:g} m, as far as warpfish keeps positions exact (to 2 nm in float64)"


def _light_rules(L: Any) -> tuple[str, str] | None:
    lo, hi = L.distance
    if not lo <= hi:
        return "distance", f"needs low <= high, got {list(L.distance)}"
    if lo < MIN_LIGHT_DISTANCE:
        return "distance", (f"{lo:g} m: a light must start at least {MIN_LIGHT_DISTANCE * 1000:g} mm from the eye "
                            f"(the fitness is progress as a fraction of the start distance)")  # fmt: skip
    for i, p in enumerate(L.positions):
        d = math.hypot(*p)
        if d < MIN_LIGHT_DISTANCE:
            return "positions", (f"entry {i} {list(p)} is {d:g} m from the eye: a light must start at least "
                                 f"{MIN_LIGHT_DISTANCE * 1000:g} mm from it (the fitness is progress as a fraction "
                                 f"of the start distance)")  # fmt: skip
        if d > MAX_POSITION:
            return "positions", f"entry {i} is {d:g} m from the eye, {_TOO_FAR}"
    if hi > MAX_POSITION or L.depth > MAX_POSITION:
        key = "distance" if hi > MAX_POSITION else "depth"
        return key, f"{max(hi, L.depth):g} m, {_TOO_FAR}"
    return None


def _tank_rules(t: Any) -> tuple[str, str] | None:
    lo, hi = t.random_radius
    if not lo <= hi:
        return "random_radius", f"needs low <= high, got {list(t.random_radius)}"
    for key in ("obstacles", "obstacle_radius", "obstacle_span"):
        lo, hi = getattr(t, key)
        if not lo <= hi:
            return key, f"needs low <= high, got {list(getattr(t, key))}"
    if t.obstacles[1] > MAX_OBSTACLES:
        return "obstacles", f"at most {MAX_OBSTACLES} posts a trial, got {list(t.obstacles)}"
    if t.walls == "cylinder" and t.size[0] != t.size[1]:
        return "size", f"a cylinder's size[0] and size[1] are its diameter, got {list(t.size)}"
    for i, c in enumerate(t.cylinders):
        if c[2] <= 0:
            return "cylinders", f"entry {i} {list(c)}: the radius (third value) must be > 0 m"
    for i, c in enumerate(t.spheres):
        if c[3] <= 0:
            return "spheres", f"entry {i} {list(c)}: the radius (fourth value) must be > 0 m"
    if t.walls != "none" and any(r > s for r, s in zip(t.region, t.size, strict=True)):
        return "region", f"{list(t.region)} m is larger than the tank ({list(t.size)} m)"
    if math.hypot(*t.centre) > MAX_POSITION:
        return "centre", f"{math.hypot(*t.centre):g} m from the origin, {_TOO_FAR}"
    return None


TABLE_CHECKS.update(brain=_brain_rules, evolution=_evolution_rules, light=_light_rules, tank=_tank_rules)


# -- typed sections ------------------------------------------------------------------------------
_PYTHON_TYPES: dict[str, Any] = {
    "float": float,
    "int": int,
    "bool": bool,
    "str": str,
    "strs": tuple[str, ...],
    "floats": tuple[float, ...],
    "ints": tuple[int, ...],
    "vec3": tuple[float, float, float],
    "vec3s": tuple[tuple[float, float, float], ...],
    "vec4s": tuple[tuple[float, float, float, float], ...],
}


def _freeze(v: Any) -> Any:
    """Lists (of lists) as tuples: a section's values are immutable."""
    return tuple(_freeze(x) for x in v) if isinstance(v, list | tuple) else v


def _thaw(v: Any) -> Any:
    """Tuples (of tuples) as lists: the JSON/TOML form."""
    return [_thaw(x) for x in v] if isinstance(v, tuple) else v


class Section:
    """Base of the typed, frozen tables of a :class:`Scene`: one class per :data:`SCHEMA`
    table (``SECTIONS[table]``, e.g. :data:`SolverSection`), made from it by
    :func:`_section_class`, so that SCHEMA alone says which keys a table has, their types,
    defaults and checks. Every key is an attribute (lists as tuples); leaving a key out takes
    SCHEMA's default. Making one checks and converts every key as a scene file's would be and
    then the table's own rules (:data:`TABLE_CHECKS`), raising :class:`SceneError` ``[table]
    key: ...`` (the loader puts the file's name in front); a section that exists is valid.
    """

    table: ClassVar[str] = ""
    schema: ClassVar[dict[str, Field]] = {}

    def __post_init__(self) -> None:
        for key, f in self.schema.items():
            where = f"[{self.table}] {key}"
            v = getattr(self, key)
            if v is _REQUIRED:
                raise SceneError(f"{where}: missing (required, unit {f.unit})")
            v = _coerce(f, v, where)
            if f.check is not None:
                msg = f.check(v)
                if msg:
                    raise SceneError(f"{where}: {msg}, got {v!r}")
            object.__setattr__(self, key, _freeze(v))
        rules = TABLE_CHECKS.get(self.table)
        broken = rules(self) if rules else None
        if broken:
            raise SceneError(f"[{self.table}] {broken[0]}: {broken[1]}")

    def to_dict(self) -> dict[str, Any]:
        """The table as plain values (lists, not tuples), as a scene file or JSON holds it."""
        return {key: _thaw(getattr(self, key)) for key in self.schema}


def _section_class(table: str, schema: dict[str, Field] | None = None) -> type[Section]:
    """The frozen dataclass of ``[table]``: one keyword-only field per key of ``schema``
    (default: ``SCHEMA[table]``), typed by its kind, defaulting to its default (required keys
    have none). Adding or removing a key in SCHEMA is all it takes to change a section."""
    schema = SCHEMA[table] if schema is None else schema
    spec = [
        (key, _PYTHON_TYPES[f.kind], field(default=_REQUIRED if f.required else _freeze(f.default)))
        for key, f in schema.items()
    ]
    keys = "\n".join(f"- ``{key}`` ({f.unit}): {f.doc}" for key, f in schema.items())
    doc = f"The scene's ``[{table}]`` table (see :class:`Section`); its keys, from :data:`SCHEMA`:\n\n{keys}\n"
    name = f"{table.title()}Section"
    cls = make_dataclass(name, spec, bases=(Section,), frozen=True, kw_only=True,
                         namespace={"table": table, "schema": schema, "__doc__": doc})  # fmt: skip
    cls.__module__ = __name__  # importable by name (pickle) as warpfish.scene.<name>
    return cls


SECTIONS: dict[str, type[Section]] = {table: _section_class(table) for table in SCHEMA}
"""The section class of every table, in SCHEMA's order."""
BodySection = SECTIONS["body"]
JointsSection = SECTIONS["joints"]
MusclesSection = SECTIONS["muscles"]
WaterSection = SECTIONS["water"]
WorldSection = SECTIONS["world"]
SolverSection = SECTIONS["solver"]
DriveSection = SECTIONS["drive"]
SensorSection = SECTIONS["sensor"]
BrainSection = SECTIONS["brain"]
LightSection = SECTIONS["light"]
EvolutionSection = SECTIONS["evolution"]
GpuSection = SECTIONS["gpu"]
FishSection = SECTIONS["fish"]
TankSection = SECTIONS["tank"]
PredatorSection = SECTIONS["predator"]
assert all(globals()[cls.__name__] is cls for cls in SECTIONS.values()), "every table needs its module-level name"


REMOVED_KEYS: dict[tuple[str, str], str] = {
    ("solver", "kernel"): "the solver has one kernel",
    ("gpu", "kernel"): "the solver has one kernel, on a GPU as on the CPU",
}
"""Keys that scenes of earlier versions had, ``(table, key)`` -> why they went: a scene that
still gives one is refused with a line that names it and says to delete it (an unknown key
that never existed gets the list of known keys instead)."""

REMOVED_KEYS_ONE_VALUE: dict[tuple[str, str], str] = {("solver", "kernel"): "fish", ("gpu", "kernel"): "fish"}
"""The value each of :data:`REMOVED_KEYS` had in every run that the current code can continue
(``fish``, the one kernel left): a run record that holds it is read without it."""


def without_removed_keys(data: dict[str, Any]) -> dict[str, Any]:
    """A run record's scene mapping (a run's ``scene.json``, the scene in its ``best.npz`` or
    checkpoint, as earlier versions wrote them) without the :data:`REMOVED_KEYS` whose value is
    :data:`REMOVED_KEYS_ONE_VALUE`'s: the key chose nothing, so an old run resumes, replays and
    exports as before. A scene file written by hand (TOML) is refused instead, so that its line
    goes; any other value of a removed key is refused in records too. ``data`` is not changed."""
    out = {table: dict(keys) if isinstance(keys, dict) else keys for table, keys in data.items()}
    for (table, key), value in REMOVED_KEYS_ONE_VALUE.items():
        keys = out.get(table)
        if isinstance(keys, dict) and keys.get(key) == value:
            del keys[key]
    return out


def _check_keys(table: str, given: dict[str, Any], where: str) -> None:
    """Refuse a key of ``given`` that ``[table]`` does not have (``SceneError`` naming ``where``
    and the key; for a key of :data:`REMOVED_KEYS`, why it went and that the line goes)."""
    fields = SCHEMA[table]
    for key in given:
        if (table, key) in REMOVED_KEYS:
            raise SceneError(f"{where}: [{table}] {key} was removed: {REMOVED_KEYS[table, key]}; delete the line")
        if key not in fields:
            raise SceneError(f"{where}: [{table}] {key}: unknown key (known: {', '.join(fields)})")


@dataclass(frozen=True, kw_only=True)
class Scene:
    """A validated scene: one typed, frozen section per table (``scene.solver.dt``,
    ``scene.water.density``, ``scene.evolution.population``; the classes of :data:`SECTIONS`),
    every default filled in.

    Made by :func:`load_scene` or :func:`scene_from_dict` (or from sections directly); making
    one checks the rules across tables (:func:`_cross_checks`), so a scene that exists is valid
    and nothing downstream checks it again. :meth:`replace` and :meth:`override` return new,
    validated scenes; a scene is never changed. A scene pickles as it is (worker processes and
    Ray actors receive it so: unpickling runs no check). ``path`` is the file it came from (or
    ``"<dict>"``), used in error messages; :meth:`to_dict` / :meth:`to_json` give the plain
    form that scene files, ``scene.json`` and trajectories hold.
    """

    # one field per SCHEMA table, typed by its section class, then the path
    __annotations__ = {**SECTIONS, "path": str}
    path = field(default="<dict>", compare=False)

    def __post_init__(self) -> None:
        _cross_checks(self)

    def error(self, section: str, key: str, msg: str) -> SceneError:
        return SceneError(f"{self.path}: [{section}] {key}: {msg}")

    def override(self, flag: str, section: str, key: str, value: Any) -> Scene:
        """A copy with ``[section] key`` set to ``value`` by the command-line flag ``flag``,
        validated like a scene file; a refusal names the flag and the key, e.g.
        ``--amplitude 5.0: [drive] amplitude: must be in [0, 1), got 5.0``."""
        shown = f"{flag} {value!r}"
        return _renamed(self._with(section, {key: value}, shown), f"{self.path} ({shown})")

    def replace(self, section: str, **values: Any) -> Scene:
        """A copy with ``[section]`` keys set to ``values``, validated like a file (its path
        says what changed, e.g. ``fukumoto2009.toml ([solver] dt = 0.00025)``); ``self`` if no
        value changes."""
        changes = ", ".join(f"{k} = {v!r}" for k, v in values.items())
        return self._with(section, values, f"{self.path} ([{section}] {changes})")

    def _with(self, section: str, values: dict[str, Any], where: str) -> Scene:
        if section not in SCHEMA:
            raise SceneError(f"{where}: [{section}]: unknown table (known: {', '.join(SCHEMA)})")
        _check_keys(section, values, where)
        old = getattr(self, section)
        try:
            new = dataclasses.replace(old, **values)
        except SceneError as exc:
            raise SceneError(f"{where}: {exc}") from None
        if new == old:
            return self
        return dataclasses.replace(self, **{section: new}, path=where)

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """``{table: {key: value}}`` with every key, lists as lists: what ``scene.json`` holds
        (:func:`scene_from_dict` reads it back to an equal scene)."""
        return {table: getattr(self, table).to_dict() for table in SCHEMA}

    def to_json(self, indent: int | None = None) -> str:
        return json.dumps(self.to_dict(), indent=indent)


def _renamed(scene: Scene, path: str) -> Scene:
    """A copy of ``scene`` (valid already: not checked again) with another ``path``."""
    out = copy.copy(scene)
    object.__setattr__(out, "path", path)
    return out


def _coerce(f: Field, v: Any, where: str) -> Any:
    """``v`` as the kind of ``f`` (lists as lists), or :class:`SceneError` ``where: ...``."""

    def bad(msg: str) -> SceneError:
        return SceneError(f"{where}: {msg}")

    def num(x: Any) -> float:
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            raise bad(f"expected a number, got {x!r}")
        if not math.isfinite(x):
            raise bad(f"must be finite, got {x!r}")
        if abs(x) > FLOAT32_MAX or 0 < abs(x) < FLOAT32_TINY:
            raise bad(f"{x!r} is beyond float32's range, in which the kernels compute (0, or 1.2e-38 to 3.4e+38 "
                      f"in magnitude)")  # fmt: skip
        return float(x)

    if f.kind == "float":
        return num(v)
    if f.kind == "int":
        if isinstance(v, bool) or not isinstance(v, int):
            raise bad(f"expected an integer, got {v!r}")
        return int(v)
    if f.kind == "bool":
        if not isinstance(v, bool):
            raise bad(f"expected true or false, got {v!r}")
        return v
    if f.kind == "str":
        if not isinstance(v, str):
            raise bad(f"expected a string, got {v!r}")
        if f.choices and v not in f.choices:
            raise bad(f"must be one of {', '.join(f.choices)}, got {v!r}")
        return v
    if f.kind == "strs":
        if not isinstance(v, list | tuple) or not all(isinstance(x, str) for x in v):
            raise bad(f"expected a list of strings, got {v!r}")
        if f.choices:
            for x in v:
                if x not in f.choices:
                    raise bad(f"each must be one of {', '.join(f.choices)}, got {x!r}")
            if not v:
                raise bad("needs at least one entry")
            if len(set(v)) != len(v):
                raise bad(f"lists an entry twice: {list(v)!r}")
        return list(v)
    if f.kind in ("vec3s", "vec4s"):
        n = 3 if f.kind == "vec3s" else 4
        if not isinstance(v, list | tuple):
            raise bad(f"expected a list of [{', '.join('xyzr'[:n] if n == 4 else 'xyz')}] entries, got {v!r}")
        entry = Field("floats", None, f.unit, f.doc, length=n)
        return [_coerce(entry, p, f"{where}[{i}]") for i, p in enumerate(v)]
    if f.kind in ("floats", "ints", "vec3"):
        if not isinstance(v, list | tuple) or (not v and not f.allow_empty):
            raise bad(f"expected a non-empty list, got {v!r}")
        n = 3 if f.kind == "vec3" else f.length
        if n is not None and len(v) != n:
            raise bad(f"expected {n} values, got {len(v)}")
        if f.kind == "ints":
            out = []
            for x in v:
                if isinstance(x, bool) or not isinstance(x, int):
                    raise bad(f"expected integers, got {x!r}")
                out.append(int(x))
            return out
        return [num(x) for x in v]
    raise AssertionError(f.kind)


def scene_from_dict(data: dict[str, Any], path: str = "<dict>") -> Scene:
    """Validate a parsed scene mapping (``{table: {key: value}}``, as a TOML file or
    ``scene.json`` holds it) against :data:`SCHEMA` and fill in defaults.

    Raises :class:`SceneError` naming ``path`` and the offending ``[section] key``.
    """
    for section in data:
        if section not in SCHEMA:
            raise SceneError(f"{path}: [{section}]: unknown table (known: {', '.join(SCHEMA)})")
        if not isinstance(data[section], dict):
            raise SceneError(f"{path}: [{section}]: expected a table")
    sections: dict[str, Section] = {}
    for table, cls in SECTIONS.items():
        given = data.get(table, {})
        _check_keys(table, given, path)
        try:
            sections[table] = cls(**given)
        except SceneError as exc:
            raise SceneError(f"{path}: {exc}") from None
    return Scene(**sections, path=path)


def _cross_checks(scene: Scene) -> None:
    """The rules across tables (and the body's own: mesh files, plate counts, muscle pairs);
    run when a :class:`Scene` is made."""
    body, muscles = scene.body, scene.muscles
    n = len(body.plate_widths)
    meshes = body.plate_meshes
    if meshes and len(meshes) != 2 * n:
        raise scene.error("body", "plate_meshes", f"needs {2 * n} entries (L1..L{n}, R1..R{n}), got {len(meshes)}")
    for i, m in enumerate(meshes):
        if m and not Path(m).is_file():
            raise scene.error("body", "plate_meshes", f"entry {i}: no such file {m}")
    if n < 2:
        raise scene.error("body", "plate_widths", f"need at least 2 plates per side, got {n}")
    pairs, lengths = muscles.pair_plates, muscles.natural_lengths
    if len(pairs) != len(lengths):
        raise scene.error("muscles", "natural_lengths", f"has {len(lengths)} values but pair_plates has {len(pairs)}")
    for i, p in enumerate(pairs):
        if p >= n:
            raise scene.error("muscles", "pair_plates", f"plate index {p} out of range (0..{n - 1})")
        if i and p <= pairs[i - 1]:
            raise scene.error("muscles", "pair_plates", "must be strictly increasing (head to tail)")
    if 2 * n > PLATE_CAPACITY:
        raise scene.error(
            "body", "plate_widths", f"{n} plates per side; the solver holds at most {PLATE_CAPACITY // 2} per side"
        )
    _body_mass_checks(scene)
    check_springs(scene, default_dt=SCHEMA["solver"]["dt"].default)
    _rate_checks(scene)
    _placement_checks(scene)
    _trial_checks(scene)
    _light_path_checks(scene)
    _contact_checks(scene)


def _contact_checks(scene: Scene) -> None:
    """The contact spring is explicit: in a scene with tanks, its angular frequency times dt
    must stay below 1 (the symplectic step is stable below 2; 1 keeps a margin for a plate hit
    at a corner, whose effective mass is a quarter of its own)."""
    from .tank import uses_tanks

    if not uses_tanks(scene):
        return  # no tank: nothing touches
    f, dt = scene.tank.contact_frequency, scene.solver.dt
    if 2.0 * math.pi * f * dt >= 1.0:
        raise scene.error(
            "tank",
            "contact_frequency",
            f"{f:g} Hz is not below 1 / (2 pi dt) = {1.0 / (2.0 * math.pi * dt):.4g} Hz, the explicit contact "
            f"step's limit at [solver] dt {dt:g} s",
        )


def _body_mass_checks(scene: Scene) -> None:
    """Every plate's mass and moments of inertia (as a box of its width, height and thickness)
    and their inverses must be float32 numbers, finite and not denormal: the kernels divide by
    them in float32. (Each key is within float32's range; their products may not be.)"""
    b = scene.body
    for i, width in enumerate(b.plate_widths):
        mass = b.plate_density * width * b.plate_height * b.plate_thickness
        sides = sorted((width, b.plate_height, b.plate_thickness))
        values = (mass, mass / 12.0 * (sides[0] ** 2 + sides[1] ** 2), mass / 12.0 * (sides[1] ** 2 + sides[2] ** 2))
        if not all(FLOAT32_TINY <= v <= FLOAT32_MAX and FLOAT32_TINY <= 1.0 / v <= FLOAT32_MAX for v in values):
            raise scene.error(
                "body",
                "plate_density",
                f"{b.plate_density:g} kg/m^3 makes plate {i} weigh {mass:.3g} kg (least moment of inertia "
                f"{values[1]:.3g} kg m^2): the kernels divide by masses and moments in float32, which holds "
                f"them and their inverses only between 1.2e-38 and 3.4e+38",
            )


def _placement_checks(scene: Scene) -> None:
    """The fish starts within :data:`MAX_POSITION` of the world origin."""
    d = math.hypot(*scene.fish.position)
    if d > MAX_POSITION:
        raise scene.error("fish", "position", f"{d:g} m from the origin, {_TOO_FAR}")


def _trial_checks(scene: Scene) -> None:
    """Mirrored trials come in pairs: ``[light] mirror`` needs an even number of trials (one
    trial is not mirrored), in ``[evolution]`` and, where it sets its own, in ``[gpu]``."""
    if not scene.light.mirror:
        return
    for table, trials in (("evolution", scene.evolution.trials), ("gpu", scene.gpu.trials)):
        if trials > 1 and trials % 2:
            raise scene.error(
                table,
                "trials",
                f"{trials} trials with [light] mirror = true leave one light without its mirror image; "
                f"use an even number of trials (or one), or set [light] mirror = false",
            )


def _light_path_checks(scene: Scene) -> None:
    """A turning light's arcs last at least one control period (the brain sees the light once a
    period; shorter arcs would only multiply the path's storage, one arc per interval a fish)."""
    L = scene.light
    period = 1.0 / scene.brain.control_rate
    if L.speed > 0 and L.turn_rate > 0 and L.turn_interval < period:
        raise scene.error(
            "light",
            "turn_interval",
            f"{L.turn_interval:g} s is shorter than one control period (1 / [brain] control_rate = {period:g} s)",
        )


def _rate_checks(scene: Scene) -> None:
    """Frequencies against the rates that sample them: the drive at every substep, the brain's
    clock at every control step, the control steps between substeps."""
    dt = scene.solver.dt
    nyquist = 0.5 / dt
    f = scene.drive.frequency
    if f >= nyquist:
        raise scene.error(
            "drive", "frequency", f"{f:g} Hz is not below {nyquist:g} Hz, the substeps' Nyquist frequency (dt {dt:g} s)"
        )
    brain = scene.brain
    rate = brain.control_rate
    if rate > 1.0 / dt:
        raise scene.error("brain", "control_rate", f"{rate:g} Hz is faster than the substeps (1 / dt = {1 / dt:g} Hz)")
    hi = brain.clock_frequency[1]
    if hi >= 0.5 * rate:
        raise scene.error(
            "brain",
            "clock_frequency",
            f"{hi:g} Hz is not below {0.5 * rate:g} Hz, the Nyquist frequency of [brain] control_rate",
        )
    per_period = 1.0 / (rate * dt)
    if per_period > MAX_CLOCK_STEPS:
        raise scene.error(
            "solver",
            "dt",
            f"{dt:g} s makes {per_period:.3g} substeps per control period of [brain] control_rate {rate:g} Hz, "
            f"more than the substep clock counts exactly ({MAX_CLOCK_STEPS:,})",
        )
    episode = scene.evolution.episode_seconds
    steps = episode * rate
    if round(steps) < 1:
        raise scene.error(
            "evolution",
            "episode_seconds",
            f"{episode:g} s is shorter than one control period (1 / [brain] control_rate = {1.0 / rate:g} s): "
            f"the brain would never act",
        )
    if steps > MAX_CLOCK_STEPS:
        raise scene.error(
            "evolution",
            "episode_seconds",
            f"{episode:g} s is {steps:.3g} control steps at [brain] control_rate {rate:g} Hz, more than the "
            f"brain's float32 clock tells apart ({MAX_CLOCK_STEPS:,}, {MAX_CLOCK_STEPS / rate:,.0f} s)",
        )


def load_scene(path: str | Path) -> Scene:
    """Read and validate a scene TOML file (or the ``scene.json`` a run directory keeps). Bare
    names (``fukumoto2009.toml``) are also looked up among the scenes installed with the package."""
    p = Path(path)
    if p.is_symlink() and not p.exists():  # not "not on disk": a link that leads nowhere
        raise SceneError(f"{path}: a symlink to {os.readlink(p)}, which does not exist (or loops)")
    if not p.exists():
        packaged = resources.files("warpfish.scenes").joinpath(p.name)
        if packaged.is_file():
            p = Path(str(packaged))
        else:
            raise SceneError(f"{path}: no such scene file")
    if p.is_dir():
        raise SceneError(f"{path}: is a directory, not a scene file")
    if not p.is_file():  # a device or a pipe: reading it might never end
        raise SceneError(f"{path}: not a regular file (a scene is a TOML file, or a run's scene.json)")
    if p.stat().st_size > MAX_SCENE_BYTES:
        raise SceneError(f"{path}: {p.stat().st_size:,} bytes, too large for a scene file (at most "
                         f"{MAX_SCENE_BYTES:,})")  # fmt: skip
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise SceneError(f"{path}: cannot read it ({exc})") from exc
    try:
        data = json.loads(text) if p.suffix == ".json" else tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"{path}: not valid TOML: {exc}") from exc
    except json.JSONDecodeError as exc:
        raise SceneError(f"{path}: not valid JSON: {exc}") from exc
    if not isinstance(data, dict):
        raise SceneError(f"{path}: expected tables, got {type(data).__name__}")
    if p.suffix == ".json":  # a run's record of its scene, perhaps of an earlier version
        data = without_removed_keys(data)
    body = data.get("body")
    meshes = body.get("plate_meshes") if isinstance(body, dict) else None
    if isinstance(meshes, list):  # relative to the scene file, kept absolute from here on
        data["body"]["plate_meshes"] = [
            str((p.parent / m).resolve()) if isinstance(m, str) and m else m for m in meshes
        ]
    return scene_from_dict(data, str(path))


def default_scene_path() -> Path:
    """Path of the installed ``fukumoto2009.toml``."""
    return Path(str(resources.files("warpfish.scenes").joinpath("fukumoto2009.toml")))


def schema_markdown() -> str:
    """The scene-format table of docs/scene.md, generated from :data:`SCHEMA`."""
    lines = ["| table | key | unit | default | meaning |", "| --- | --- | --- | --- | --- |"]
    for section, fields in SCHEMA.items():
        for key, f in fields.items():
            d = "required" if f.required else f"`{f.default}`".replace("True", "true").replace("False", "false")
            lines.append(f"| `[{section}]` | `{key}` | {f.unit} | {d} | {f.doc} |")
    return "\n".join(lines)
