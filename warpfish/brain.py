"""Brains: the network shape, the genome layout, a numpy reference forward pass, and
:class:`Brain`, which evaluates every fish's network in a Warp kernel.

Genome layout (a flat float32 vector, ``genome_size`` long), in this order:

1. for each layer ``l`` (hidden layers, then the output layer of ``pairs`` neurons):
   ``W_l`` [n_out, n_in] row-major, then ``b_l`` [n_out];
2. with ``recurrence = "elman"``: ``R`` [h0, h0] (the first hidden layer's feedback);
3. with ``clock = true``: one gene ``c``; the clock frequency is
   ``f = f_lo + (f_hi - f_lo) sigmoid(c)`` (Hz).

Inputs (``n_inputs``, named by :meth:`BrainConfig.input_names`): the photosensor values of
``[sensor] inputs``, then two per neighbour sector and one per range ray (``[sensor]
neighbours``, ``rays``), then 10 hinge angles or 8 muscle strains (or none), then sin and cos of
the clock, then (``[brain] modulation``) each sense value (the photosensor's and the tank's)
times sin and times cos of the clock; see :mod:`warpfish.kernels.brain`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp

from warpfish.kernels.brain import BrainData, Episode, Network, Sensor, brain_control
from warpfish.kernels.drive import advance_clock
from warpfish.kernels.enums import Activation, Proprioception, SensorInput

from .lights import LightPaths
from .model import Model
from .scene import BrainSection, LightSection, Scene, SensorSection
from .tank_device import alone
from .trajectory import FishDescription

__all__ = ["BrainConfig", "Brain", "GenomeError", "numpy_forward"]


class GenomeError(ValueError):
    """A genome (or a genome file) does not fit the scene's brain."""


@dataclass(frozen=True)
class BrainConfig:
    """Network shape. ``hidden`` neuron counts; ``pairs`` outputs (one per muscle pair);
    ``proprio`` input count (hinges or muscles); ``sensor_inputs`` the photosensor's inputs
    (``[sensor] inputs``); ``modulation`` the senses' products with the clock; see the module
    docstring."""

    hidden: tuple[int, ...]
    activation: str
    recurrence: str
    proprioception: str
    proprio: int
    clock: bool
    clock_frequency: tuple[float, float]
    pairs: int
    amplitude: float
    control_rate: float
    sensor_inputs: tuple[str, ...] = ("intensity", "bearing", "elevation", "distance")
    modulation: bool = False
    neighbours: int = 0
    rays: int = 0
    ray_spread: float = 0.0  # rad: the fan of the rays (ray k at -spread / 2 + spread k / (rays - 1), + left)

    @classmethod
    def from_section(cls, brain: BrainSection, fish: FishDescription, sensor: SensorSection) -> BrainConfig:
        """The network of a scene's ``[brain]`` section (checked when the section was made)
        for the body ``fish`` describes (its hinges, muscles and muscle pairs) and the eye of
        its ``[sensor]`` section (which inputs it gives)."""
        pairs = int(np.max(fish.muscle_pair)) + 1 if fish.muscle_count else 0
        return cls._of(brain, sensor, int(fish.hinge.sum()), fish.muscle_count, pairs)

    @classmethod
    def _of(cls, brain: BrainSection, sensor: SensorSection, hinges: int, muscles: int, pairs: int) -> BrainConfig:
        """The network of ``[brain]`` and ``[sensor]`` for a body of ``hinges`` hinges,
        ``muscles`` muscles and ``pairs`` muscle pairs."""
        proprio = {"hinges": hinges, "muscles": muscles, "none": 0}[brain.proprioception]
        return cls(
            hidden=brain.hidden,
            activation=brain.activation,
            recurrence=brain.recurrence,
            proprioception=brain.proprioception,
            proprio=proprio,
            clock=brain.clock,
            clock_frequency=brain.clock_frequency,
            pairs=pairs,
            amplitude=brain.amplitude,
            control_rate=brain.control_rate,
            sensor_inputs=tuple(sensor.inputs),
            modulation=brain.modulation,
            neighbours=sensor.neighbours,
            rays=sensor.rays,
            ray_spread=sensor.ray_spread,
        )

    @classmethod
    def from_scene(cls, scene: Scene) -> BrainConfig:
        """The network of ``scene``'s ``[brain]`` for its fish, from the fish's layout alone
        (:mod:`warpfish.layout`, the joints and muscles the builder would add: no fish and no
        model is built)."""
        from .layout import fish_joints, fish_muscles, fish_plates

        outline, _ = fish_plates(scene)
        joints, muscles = fish_joints(scene, outline), fish_muscles(scene, outline)
        hinges = sum(j["kind"] == "hinge" for j in joints)
        pairs = max(int(m["pair"]) for m in muscles) + 1 if muscles else 0
        return cls._of(scene.brain, scene.sensor, hinges, len(muscles), pairs)

    def input_names(self) -> list[str]:
        """The name of every network input, in order: the photosensor's (``bearing``), the
        tank's (``neighbour0_distance``, ``ray2``), the proprioception's (``hinge3``,
        ``muscle7``), the clock's (``clock_sin``, ``clock_cos``), the products
        (``bearing*clock_sin``, ``ray2*clock_cos``)."""
        names = self.sense_names()
        kind = {"hinges": "hinge", "muscles": "muscle"}.get(self.proprioception, "")
        names += [f"{kind}{i}" for i in range(self.proprio)]
        if self.clock:
            names += ["clock_sin", "clock_cos"]
            if self.modulation:
                names += [f"{x}*{c}" for x in self.sense_names() for c in ("clock_sin", "clock_cos")]
        return names

    def sense_names(self) -> list[str]:
        """The sense inputs, in order: the photosensor's, then the tank's (neighbours, rays)."""
        names = list(self.sensor_inputs)
        names += [f"neighbour{k}_{q}" for k in range(self.neighbours) for q in ("distance", "heading")]
        return names + [f"ray{k}" for k in range(self.rays)]

    @property
    def n_inputs(self) -> int:
        n = len(self.sensor_inputs) + 2 * self.neighbours + self.rays
        return n + self.proprio + ((2 + 2 * n * self.modulation) if self.clock else 0)

    @property
    def layer_sizes(self) -> list[int]:
        return [self.n_inputs, *self.hidden, self.pairs]

    def layout(self) -> list[tuple[str, tuple[int, ...], int]]:
        """(name, shape, offset) of every block of the genome."""
        out, off = [], 0
        sizes = self.layer_sizes
        for i in range(len(sizes) - 1):
            n_in, n_out = sizes[i], sizes[i + 1]
            out.append((f"W{i}", (n_out, n_in), off))
            off += n_out * n_in
            out.append((f"b{i}", (n_out,), off))
            off += n_out
        if self.recurrence == "elman":
            h = self.hidden[0]
            out.append(("R", (h, h), off))
            off += h * h
        if self.clock:
            out.append(("clock", (1,), off))
        return out

    @property
    def genome_size(self) -> int:
        name, shape, off = self.layout()[-1]
        return off + int(np.prod(shape))

    def clock_hz(self, genome: np.ndarray) -> float:
        """The clock frequency (Hz) a genome sets (nan without a clock)."""
        if not self.clock:
            return float("nan")
        lo, hi = self.clock_frequency
        return lo + (hi - lo) / (1.0 + np.exp(-float(genome[self.genome_size - 1])))

    def check_genomes(self, genomes: np.ndarray, where: str = "genomes") -> np.ndarray:
        """[P, G] float32 array, or :class:`GenomeError` naming the problem."""
        g = np.asarray(genomes, dtype=np.float32)
        if g.ndim == 1:
            g = g[None]
        if g.ndim != 2 or g.shape[1] != self.genome_size:
            raise GenomeError(
                f"{where}: genome length {g.shape[-1]} does not match the scene's brain "
                f"({self.genome_size} = layers {self.layer_sizes}, recurrence {self.recurrence}, clock {self.clock}, "
                f"modulation {self.modulation})"
            )
        bad = ~np.isfinite(g).all(axis=1)
        if bad.any():
            raise GenomeError(f"{where}: genome {int(np.argmax(bad))} contains NaN or infinity")
        return g


def numpy_forward(config: BrainConfig, genome: np.ndarray, inputs: np.ndarray, context: np.ndarray | None = None):
    """Reference forward pass (float64): outputs u [pairs] and the new Elman context."""
    g = np.asarray(genome, dtype=np.float64)
    blocks = {name: g[off : off + int(np.prod(shape))].reshape(shape) for name, shape, off in config.layout()}
    x = np.asarray(inputs, dtype=np.float64)
    n_layers = len(config.layer_sizes) - 1
    new_context = None
    for i in range(n_layers):
        a = blocks[f"W{i}"] @ x + blocks[f"b{i}"]
        if i == 0 and config.recurrence == "elman":
            a = a + blocks["R"] @ (np.zeros(config.hidden[0]) if context is None else context)
        if i == n_layers - 1:
            x = np.tanh(a)
        else:
            x = np.maximum(a, 0.0) if config.activation == "relu" else np.tanh(a)
        if i == 0 and config.recurrence == "elman":
            new_context = x.copy()
    return x, new_context


def fish_reach(fish: FishDescription) -> float:
    """m: how far from the centre of its first plate any point of a fish's plates can be, however
    it bends: the joints keep each plate's centre within the loop's half perimeter (half the sum
    of every plate's length) of it, and a plate's corners within its half diagonal of its centre."""
    size = np.asarray(fish.plate_size, dtype=np.float64)
    return float(0.5 * size[:, 0].sum() + np.max(0.5 * np.hypot(size[:, 0], size[:, 2]) + 0.5 * size[:, 1]))


class Brain:
    """Device arrays and the launch of ``brain_control`` for ``fish_count`` fish of ``model``.

    ``brain`` and ``sensor``: the scene's ``[brain]`` (the network) and ``[sensor]`` (the
    photosensor) sections. ``genomes`` [P, G] are shared by ``trials`` consecutive fish each
    (fish ``f`` uses genome ``f // trials``); :meth:`reset` takes the light of every fish.

    The kernel's structs (:mod:`warpfish.kernels.brain`) are built once, here, over the arrays
    below: ``kernel_network`` (:class:`~warpfish.kernels.brain.Network`), ``kernel_sensor``
    (:class:`~warpfish.kernels.brain.Sensor`), ``kernel_episode``
    (:class:`~warpfish.kernels.brain.Episode`: ``fish_light``, ``fish_light_path``,
    ``fish_seed``, ``control_step``; the light's speed and arc length from ``light``, the
    scene's ``[light]``, and room for ``arcs`` arcs a path) and ``kernel_data``
    (:class:`~warpfish.kernels.brain.BrainData`: ``context``, ``activations``, ``distance``,
    ``min_distance``, ``distance_sum``, ``unstable``).
    """

    def __init__(
        self,
        brain: BrainSection,
        sensor: SensorSection,
        model: Model,
        trials: int = 1,
        light: LightSection | None = None,
        arcs: int = 1,
        *,
        fish_count: int,
        tanks=None,
    ):
        if fish_count < 1 or fish_count % trials:
            raise ValueError(f"fish_count {fish_count} is not a positive multiple of trials {trials}")
        self.fish_count = int(fish_count)
        self.model = model
        if tanks is not None and tanks.fish_count != self.fish_count:
            raise ValueError(f"tanks of {tanks.fish_count} fish for a brain of {fish_count}")
        self.tanks = tanks  # a DeviceTanks (the neighbour and range senses' world), or None: fish alone
        model.kernel_model  # noqa: B018 (built here: its host copies would break a CUDA graph capture of apply())
        self.sensor = sensor
        self.config = BrainConfig.from_section(brain, model.description, sensor)
        self.trials = int(trials)
        c, dev, F = self.config, model.device, self.fish_count
        self.control_dt = 1.0 / c.control_rate
        self.layer_sizes = wp.array(np.asarray(c.layer_sizes, np.int32), dtype=int, device=dev)
        offsets = [off for name, _, off in c.layout() if name.startswith("W")]
        self.layer_offsets = wp.array(np.asarray(offsets, np.int32), dtype=int, device=dev)
        named = {name: off for name, _, off in c.layout()}
        self.recurrent_offset = named.get("R", -1)
        self.clock_gene = named.get("clock", -1)
        self.genomes = wp.zeros((F // trials, c.genome_size), dtype=float, device=dev)
        self.light_speed = float(light.speed) if light is not None else 0.0
        self.light_interval = float(light.turn_interval) if light is not None else 1.0
        self.fish_light = wp.zeros(F, dtype=wp.vec3d, device=dev)
        self.fish_light_path = wp.zeros((F, max(1, int(arcs))), dtype=wp.vec4d, device=dev)
        self.fish_seed = wp.zeros(F, dtype=int, device=dev)
        self.control_step = wp.zeros(1, dtype=int, device=dev)
        width = max(c.layer_sizes)
        self.context = wp.zeros((F, c.hidden[0] if c.hidden else 1), dtype=float, device=dev)
        self.activations = wp.zeros((F, 3, width), dtype=float, device=dev)
        self.min_distance = wp.zeros(F, dtype=float, device=dev)
        self.distance_sum = wp.zeros(F, dtype=float, device=dev)
        self.unstable = wp.zeros(F, dtype=int, device=dev)
        self.distance = wp.zeros(F, dtype=float, device=dev)
        codes = [int(SensorInput.parse(name)) for name in c.sensor_inputs]
        self.sensor_inputs = wp.array(np.asarray(codes, np.int32), dtype=int, device=dev)
        self.head_left, self.head_right = model.description.head
        self.head_half_length = float(model.plate_size[self.head_left, 0]) * 0.5
        self._build_structs()

    def _build_structs(self) -> None:
        c, s = self.config, self.sensor
        net = Network()
        net.genomes, net.trials = self.genomes, self.trials
        net.layer_sizes, net.layer_offsets = self.layer_sizes, self.layer_offsets
        net.recurrent_offset, net.clock_gene = self.recurrent_offset, self.clock_gene
        net.clock_lo, net.clock_hi = c.clock_frequency
        net.activation = int(Activation.parse(c.activation))
        net.proprioception = int(Proprioception.parse(c.proprioception))
        net.amplitude = c.amplitude
        net.modulation = int(c.modulation)
        sensor = Sensor()
        sensor.head_left, sensor.head_right = self.head_left, self.head_right
        sensor.head_half_length = self.head_half_length
        sensor.eye_offset = s.eye_offset
        sensor.distance_scale = s.distance_scale
        sensor.field_of_view = s.field_of_view
        sensor.falloff = s.falloff
        sensor.noise = s.noise
        sensor.inputs = self.sensor_inputs
        sensor.body_length = float(self.model.body_length)
        sensor.neighbours, sensor.neighbour_range = int(s.neighbours), float(s.neighbour_range)
        sensor.rays, sensor.ray_range, sensor.ray_spread = int(s.rays), float(s.ray_range), float(s.ray_spread)
        sensor.fish_reach = fish_reach(self.model.description)
        episode = Episode()
        episode.light_start, episode.light_path = self.fish_light, self.fish_light_path
        episode.light_speed, episode.light_interval = self.light_speed, self.light_interval
        episode.seed, episode.control_step, episode.control_dt = self.fish_seed, self.control_step, self.control_dt
        data = BrainData()
        data.context, data.activations, data.distance = self.context, self.activations, self.distance
        data.min_distance, data.distance_sum, data.unstable = self.min_distance, self.distance_sum, self.unstable
        self.kernel_network, self.kernel_sensor, self.kernel_episode, self.kernel_data = net, sensor, episode, data

    def set_genomes(self, genomes: np.ndarray) -> None:
        """Upload genomes [P, G] (checked: length, finiteness)."""
        g = self.config.check_genomes(genomes)
        if g.shape[0] != self.genomes.shape[0]:
            raise GenomeError(f"expected {self.genomes.shape[0]} genomes, got {g.shape[0]}")
        self.genomes.assign(g)

    def reset(self, lights: LightPaths | np.ndarray, seeds: np.ndarray) -> None:
        """Start an episode: every fish's light (:class:`~warpfish.lights.LightPaths` of F
        lights, at the ``light`` section's speed and turn interval; or positions [F, 3], m, world:
        still lights), noise seeds [F] (int)."""
        if not isinstance(lights, LightPaths):
            if self.light_speed:
                raise ValueError("this brain's lights move: give their paths (warpfish.lights.LightPaths)")
            start = np.asarray(lights, np.float64).reshape(-1, 3)
            lights = LightPaths(start, np.zeros((len(start), 1, 4)), 0.0, self.light_interval)
        if (lights.speed, lights.interval) != (self.light_speed, self.light_interval) and lights.moving:
            raise ValueError(
                f"light paths at {lights.speed} m/s, arcs of {lights.interval} s; this brain's lights move at "
                f"{self.light_speed} m/s, arcs of {self.light_interval} s"
            )
        S = self.fish_light_path.shape[1]
        if lights.arcs.shape[1] > S:
            raise ValueError(f"light paths of {lights.arcs.shape[1]} arcs; this brain holds {S}")
        self.fish_light.assign(lights.start)
        self.fish_light_path.assign(lights.with_arcs(S).arcs)
        self.distance_sum.zero_()
        self.fish_seed.assign(np.asarray(seeds, np.int64).astype(np.int32))
        self.control_step.zero_()
        self.context.zero_()
        self.min_distance.fill_(np.inf)
        self.unstable.zero_()

    def apply(self, state, control) -> None:
        """Evaluate every network on ``state`` and write ``control.muscle_rest_length``."""
        m = self.model
        wp.launch(
            brain_control,
            dim=self.fish_count,
            inputs=[
                m.kernel_model,
                self.kernel_network,
                self.kernel_sensor,
                alone(m.device)[0] if self.tanks is None else self.tanks.kernel_tank,
                self.kernel_episode,
                state.plate_q,
                state.origin,
                self.kernel_data,
            ],
            outputs=[control.muscle_rest_length],
            device=m.device,
        )

    def advance(self, periods: int = 1) -> None:
        """Move the control clock (the episode's time, in control periods) on by ``periods``,
        on the device (so that a control period can be graph-captured)."""
        wp.launch(advance_clock, dim=1, inputs=[self.control_step, int(periods)], device=self.model.device)

    def inputs(self) -> np.ndarray:
        """The last network inputs [F, n_inputs] (host copy; noise included)."""
        return self.activations.numpy()[:, 0, : self.config.n_inputs].copy()
