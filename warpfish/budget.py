"""What a command will need, known before it starts: memory, refused up front when it cannot
fit, and work (fish-substeps), which the progress lines count down.

Every command asks here before it allocates anything: ``simulate`` (the batch and the
recording, :meth:`warpfish.simulate.Recording.check_memory`), ``evolve`` (:func:`evolution_need`:
the episode's fish, the strategy's state, the run's record, the champion's recorded replay,
the worker processes), ``export`` and ``movie`` of a run (:func:`replay_need`), ``export``
of a file (:func:`export_need`), and the readers of trajectory, checkpoint and genome files
(:func:`check_npz`: the arrays an npz holds, by their headers, before one is read). A
:class:`Need` lists its parts, each with the keys or flags that size it, and
:meth:`Need.check` refuses (:class:`~warpfish.errors.UsageError`) one that exceeds the memory
available (:func:`available_memory`; on a GPU also the device's free memory), naming the
largest part and what to lower.

The estimates count the arrays warpfish allocates (``benchmarks/memory.py`` lists them: 692
bytes a fish open loop, 1,489 in an evolution episode of ``light_seek.toml``), with the host
copies and Python overheads measured once (the constants below); they are estimates, within a
factor of about two, for refusing what cannot fit, not for accounting.
"""

from __future__ import annotations

import math
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import UsageError
from .trials import fish_per_trial

__all__ = [
    "Need",
    "Part",
    "available_memory",
    "check_npz",
    "device_free_memory",
    "episode_fish_bytes",
    "evolution_need",
    "export_need",
    "replay_need",
    "simulate_fish_bytes",
    "state_bytes",
]

GB = 1.0e9

RECORDING_PEAK = 5.0
"""Peak memory per byte of a recorded trajectory (float64 poses and rest lengths): the frames
as read, stacked, widened to float64, then the summary's outline and joint arrays and the
figure. Measured with tracemalloc (simulate, save, summarize, plot_midline; 1 s at 100
frames/s): 4.86 at 64 and at 256 fish; rounded up. Also used for a champion's recorded replay
(poses, then the trajectory, the outline and the movie's arrays)."""

HOST_PER_FISH = 1.5
"""Host memory per byte of device arrays of an episode's fish on the CPU (where the device is
the host): the host arrays the start state is built from and the per-fish lights, seeds and
results. Measured: 96,000 fish of ``light_seek.toml`` took 1,950 bytes each of resident
memory against 1,489 of arrays (2026-12-22, this CPU)."""

WORKER_PROCESS = 300.0e6
"""Bytes of resident memory of one spawned worker process before its fish (Python, numpy, Warp's
runtime and kernels): 249 MB measured, 257 MB with a small evaluator (2026-12-22, this CPU)."""

RECORD_PER_GENERATION = 3000
"""Bytes the run's record grows by per generation besides the genome: the log row as a dict,
as JSON and as the checkpoint's numpy string (4 bytes a character)."""

CMA_COVARIANCES = 6
"""G x G float64 matrices CMA-ES (full covariance) holds at its peak: the covariance, its
eigenvectors, and the temporaries of the rank-mu update and of the eigendecomposition."""


def available_memory() -> int | None:
    """Bytes of memory this process may still take: the kernel's MemAvailable, or less where
    a cgroup (a container) limits it; None where neither can be read."""
    have = None
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                have = int(line.split()[1]) * 1024
    except (OSError, ValueError):
        pass
    try:
        limit = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        used = int(Path("/sys/fs/cgroup/memory.current").read_text())
        if limit != "max":
            room = max(0, int(limit) - used)
            have = room if have is None else min(have, room)
    except (OSError, ValueError):
        pass
    return have


def device_free_memory(device: str) -> int | None:
    """Free bytes of a CUDA device's memory (Warp's count); None on the CPU (the host's
    :func:`available_memory` is its limit)."""
    if not str(device).startswith("cuda"):
        return None
    import warp as wp

    try:
        return int(wp.get_device(device).free_memory)
    except Exception:  # noqa: BLE001 -- no count is no refusal
        return None


@dataclass(frozen=True)
class Part:
    """One part of a :class:`Need`: what it is, its bytes on the host and on the device (a GPU:
    0 on the CPU), and what to lower to shrink it (the keys or flags)."""

    what: str
    host: float
    device: float = 0.0
    lower: str = ""


@dataclass
class Need:
    """The memory a piece of work needs, by :class:`Part`; ``what`` says the work ("evolving
    48 genomes x 4 trials ..."), ``device`` where its arrays live."""

    what: str
    device: str = "cpu"
    parts: list[Part] = field(default_factory=list)

    def add(self, what: str, host: float, device: float = 0.0, lower: str = "") -> Need:
        self.parts.append(Part(what, float(host), float(device), lower))
        return self

    @property
    def host(self) -> float:
        return sum(p.host for p in self.parts)

    @property
    def gpu(self) -> float:
        return sum(p.device for p in self.parts)

    def check(self, host_have: int | None = None, device_have: int | None = None) -> None:
        """Refuse (:class:`UsageError`) if the host part exceeds ``host_have`` (default
        :func:`available_memory`) or the device part ``device_have`` (default
        :func:`device_free_memory`); the message names the largest part and what lowers it."""
        host_have = available_memory() if host_have is None else host_have
        if self.gpu and device_have is None:
            device_have = device_free_memory(self.device)
        for kind, need, have, key in (("memory", self.host, host_have, "host"),
                                      (f"{self.device} memory", self.gpu, device_have, "device")):  # fmt: skip
            if have is None or need <= have:
                continue
            big = max(self.parts, key=lambda p: getattr(p, key))
            raise UsageError(
                f"{self.what} needs about {_size(need)} of {kind}, more than the {_size(have)} available; the "
                f"largest part, {big.what}, is {_size(getattr(big, key))}" + (f": {big.lower}" if big.lower else "")
            )


def _size(n: float) -> str:
    return f"{n / GB:,.1f} GB" if n >= 0.05 * GB else f"{n / 1e6:,.1f} MB"


# -- per fish ------------------------------------------------------------------------------------
def state_bytes(plates: int) -> int:
    """Device bytes of one fish's :class:`~warpfish.model.State`: plate poses (7 float32) and
    linear and angular velocities (3 + 3 float32) per plate, and the float64 origin."""
    return plates * (7 + 3 + 3) * 4 + 3 * 8


def simulate_fish_bytes(plates: int, muscles: int) -> int:
    """Device bytes a fish of ``warpfish simulate`` keeps: its state, its rest lengths (float32
    per muscle) and its drive (frequency, amplitude, phase lag): 692 for the paper's fish."""
    return state_bytes(plates) + 4 * muscles + 12


def episode_fish_bytes(
    plates: int, muscles: int, genome_size: int, width: int, context: int, trials: int, arcs: int = 1
) -> float:
    """Device bytes a fish of an evolution episode keeps: two states (the episode's and its
    start), rest lengths, its share of the genome (float32, shared by ``trials`` fish), the
    network's activations (3 x ``width`` float32) and Elman ``context``, the light's start
    (float64 x 3) and path (``arcs`` arcs of 4 float64) and the seed and fitness state (20
    bytes): 1,589 for ``light_seek.toml`` (4 trials a genome)."""
    light = 24 + 32 * max(arcs, 1) + 20
    return 2 * state_bytes(plates) + 4 * muscles + 4 * genome_size / trials + 12 * width + 4 * max(context, 1) + light


def _shape(scene) -> tuple[int, int, object, int]:
    from .brain import BrainConfig
    from .lights import arc_count

    plates, muscles = 2 * len(scene.body.plate_widths), 2 * len(scene.muscles.pair_plates)
    return plates, muscles, BrainConfig.from_scene(scene), arc_count(scene)


def _fish_parts(need: Need, what: str, fish: float, per_fish: float, lower: str) -> None:
    """``fish`` fish of ``per_fish`` device bytes each: on a GPU on the device (and a small
    host share), on the CPU on the host with its copies."""
    if need.device.startswith("cuda"):
        need.add(what, fish * 200.0, fish * per_fish, lower)
    else:
        need.add(what, fish * per_fish * HOST_PER_FISH, 0.0, lower)


def replay_need(scene, genomes: int = 1, where: str = "", need: Need | None = None, device: str = "cpu") -> Need:
    """What replaying ``genomes`` genomes to every held-out light of ``scene`` (a school's: in
    every held-out tank), recorded (for figures, the movie and USD export), needs: the H x
    genomes fish (x the fish of a tank) and every control step's poses and rest lengths
    (:data:`RECORDING_PEAK` times their float64 size)."""
    plates, muscles, config, arcs = _shape(scene)
    H = scene.light.held_out
    per = fish_per_trial(scene)
    fish = H * genomes * per
    steps = int(round(scene.evolution.episode_seconds * config.control_rate)) + 1
    what = f"{H:,} held-out tanks" if per > 1 else f"{H:,} held-out lights"
    need = Need(f"replaying {where or 'the champion'} in {what}", device) if need is None else need
    width = max(config.layer_sizes)
    context = config.hidden[0] if config.hidden else 1
    per_fish = episode_fish_bytes(plates, muscles, config.genome_size, width, context, 1, arcs)
    _fish_parts(need, f"the {fish:,} replayed fish", fish, per_fish, "fewer [light] held_out")
    frames = RECORDING_PEAK * steps * fish * (7 * plates + muscles + 3) * 8
    need.add(f"the replay's {steps:,} recorded control steps of {fish:,} fish", frames, 0.0,
             "fewer [light] held_out, or a shorter [evolution] episode_seconds")  # fmt: skip
    return need


def evolution_need(scene, device: str, workers: int, generations_done: int = 0) -> Need:
    """What ``warpfish evolve`` of ``scene`` (the scene it runs: ``[gpu]`` applied, the flags
    set) on ``device`` with ``workers`` local worker processes (1: in this process) needs
    over the whole run: the episode's P x K fish, the strategy's state, the run's record
    (the log and every generation's best genome, which the checkpoint holds), the worker
    processes, and the champion's recorded replay to the held-out lights at the end."""
    ev = scene.evolution
    plates, muscles, config, arcs = _shape(scene)
    P, K, N, G = ev.population, ev.trials, ev.generations, config.genome_size
    per = fish_per_trial(scene)  # a school's trial is a tank of fish
    fish = P * K * per
    need = Need(f"{scene.path}: evolving {P:,} genomes x {K:,} trials ({fish:,} fish, {G:,} genes) for {N:,} "
                f"generations", device)  # fmt: skip
    width = max(config.layer_sizes)
    context = config.hidden[0] if config.hidden else 1
    per_fish = episode_fish_bytes(plates, muscles, G, width, context, K * per, arcs)
    parts = "population x trials x fish a tank" if per > 1 else "population x trials"
    _fish_parts(need, f"the episode's {fish:,} fish ({parts})", fish, per_fish,
                "lower [evolution] population (--population) or trials")  # fmt: skip
    state = 4 * P * G * 8.0
    lower = "a smaller network ([brain] hidden) or population (--population)"
    if ev.strategy == "cma_es" and not ev.separable:
        state += CMA_COVARIANCES * float(G) * G * 8
        lower = "a smaller network ([brain] hidden), or [evolution] separable = true (a diagonal covariance)"
    elif ev.strategy == "ga":
        state += 2 * P * ev.tournament * 8.0
        lower = "a smaller network ([brain] hidden), population (--population) or [evolution] tournament"
    need.add(f"the {ev.strategy} strategy's state over {G:,} genes", state, 0.0, lower)
    need.add(f"the run's record of {N:,} generations (log rows and each generation's best genome, in the checkpoint)",
             N * (RECORD_PER_GENERATION + 12.0 * G), 0.0, "fewer [evolution] generations (--generations)")  # fmt: skip
    if workers > 1:
        need.add(f"{workers} worker processes", workers * WORKER_PROCESS, 0.0, "fewer --workers")
    return replay_need(scene, 1, need=need)


def export_need(frames: int, fish: int, plates: int, source: str, rate: float) -> Need:
    """What a USD export of ``frames`` frames of ``fish`` fish of ``plates`` plates needs: the
    time samples of every plate (translation and orientation, float64) as USD's layer holds
    them and as the writer builds them (about 4 copies)."""
    need = Need(f"exporting {frames:,} frames of {fish:,} fish from {source}", "cpu")
    need.add(f"the {frames:,} frames' time samples", 4.0 * frames * fish * plates * 7 * 8, 0.0,
             f"a lower --fps (the source has {rate:g} frames/s) or fewer --fish")  # fmt: skip
    return need


def check_npz(path: str | Path, error: type[Exception], have: int | None = None) -> None:
    """Refuse (``error``, naming ``path``) an npz file whose arrays, as their headers give
    their sizes, need more memory than is available, before any of them is read (a small
    file can hold a huge array of zeros, compressed). A file that is no zip, or no regular file
    (a device or a pipe, which zipfile would read without end), is left for the reader to
    refuse."""
    if not Path(path).is_file():
        return
    try:
        with zipfile.ZipFile(path) as z:
            total = 0
            for info in z.infolist():
                total += _array_bytes(z, info)
    except (OSError, zipfile.BadZipFile, ValueError, EOFError):
        return
    have = available_memory() if have is None else have
    if have is not None and total > have:
        raise error(f"{path}: its arrays take {_size(total)} once read, more than the {_size(have)} of memory "
                    f"available")  # fmt: skip


def _array_bytes(z: zipfile.ZipFile, info: zipfile.ZipInfo) -> int:
    """Bytes of the array stored as ``info`` by its .npy header (its uncompressed size where
    the header cannot be read)."""
    if not info.filename.endswith(".npy"):
        return info.file_size
    with z.open(info) as fh:
        try:
            version = np.lib.format.read_magic(fh)
            if version == (1, 0):
                shape, _, dtype = np.lib.format.read_array_header_1_0(fh)
            else:
                shape, _, dtype = np.lib.format.read_array_header_2_0(fh)
        except (ValueError, EOFError, OSError):
            return info.file_size
    return max(info.file_size, math.prod(shape) * dtype.itemsize)
