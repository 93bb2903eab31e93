"""Evaluation of a generation: in this process, over local worker processes, or over Ray actors.

The population is cut into equal contiguous shards (the last one padded), one per worker;
every worker keeps its compiled simulator (an :class:`~warpfish.evaluate.Evaluator` built for
one shard) warm between generations. Each generation the manager scatters the shards and
gathers the fitness. Every fish's result depends only on its genome, its light and its noise
seed (all derived from the seed, the generation and the genome index), never on the shard or
on the worker that ran it, so any number of workers gives the same log and champion.

Backends:

- one worker: the evaluator runs in this process;
- ``workers=N`` (local): N spawned processes, one per CPU core, or one per GPU (worker ``i`` on
  ``cuda:i`` modulo the GPUs present);
- ``ray="auto"`` or ``ray="HOST:PORT"``: one Ray actor per worker (``num_gpus=1`` each on
  CUDA, ``num_cpus=1`` on the CPU), on an existing cluster, or on a local one that warpfish
  starts (see :func:`ray_connect`).

The scene goes to every worker as the :class:`~warpfish.scene.Scene` object itself, pickled
(the spawned process's arguments, the Ray actor's constructor): it was checked when it was
made, here, and unpickling checks nothing again, so a worker starts on it at once.

Fault tolerance: a worker that dies (its process killed, its node lost) while it holds a
shard is dropped and that shard goes to the next free survivor; the generation completes with
the same numbers, and :meth:`GenerationEvaluator.evaluate` reports the failure (the run's log
counts it). ``WARPFISH_KILL_WORKER=GEN:WORKER`` (a fire drill, used by the tests) kills worker
``WORKER`` with SIGKILL right after it receives its shard of generation ``GEN``.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import secrets
import signal
import socket
import sys
import traceback
from collections import deque
from dataclasses import dataclass, field
from multiprocessing.connection import wait
from typing import Any

import numpy as np

from .evaluate import EpisodeResult, Evaluator, evolution_scene, fish_seeds
from .lights import LightPaths
from .scene import Scene
from .trials import Trials, fish_per_trial

__all__ = ["GenerationEvaluator", "WorkerError", "check_ray_address", "ray_connect"]

KILL_ENV = "WARPFISH_KILL_WORKER"


class WorkerError(RuntimeError):
    """A worker raised an exception (a bug, not a crash: re-raised with its traceback), or
    every worker died."""


class _Died(Exception):
    """A worker is gone (its process ended or its actor died)."""


@dataclass
class Evaluation:
    """A generation's merged result and the worker failures it survived (messages)."""

    result: EpisodeResult
    failures: list[str] = field(default_factory=list)


def _merge(parts: list[EpisodeResult], keep: int) -> EpisodeResult:
    cat = {k: np.concatenate([getattr(p, k) for p in parts])[:keep] for k in
           ("start_distance", "final_distance", "min_distance", "mean_distance", "unstable")}  # fmt: skip
    for k in ("collisions", "contact_share", "fish_touches", "deepest", "attacks", "catches"):  # in tanks only
        if parts[0].__dict__.get(k) is not None:
            cat[k] = np.concatenate([getattr(p, k) for p in parts])[:keep]
    per_fish = parts[0].fish_substeps // len(parts[0].unstable)  # every fish runs the same episode
    return EpisodeResult(**cat, fish_substeps=per_fish * keep, wall_seconds=max(p.wall_seconds for p in parts))


def _last_line(text: str) -> str:
    """The last non-empty line of a traceback: the exception itself."""
    lines = [ln.strip() for ln in str(text).splitlines() if ln.strip()]
    return lines[-1] if lines else "(no message)"


def _kill_target() -> tuple[int, int] | None:
    spec = os.environ.get(KILL_ENV, "")
    if not spec:
        return None
    gen, worker = spec.split(":")
    return int(gen), int(worker)


# -- local processes ---------------------------------------------------------------------------
def _stop_quietly(signum, frame) -> None:
    raise KeyboardInterrupt


def _process_main(conn, scene: Scene, genomes: int, trials: int, device: str) -> None:
    from .warp_init import init_warp

    # SIGTERM or SIGHUP to the process group (a batch scheduler's, a closed terminal's) ends a
    # worker as Ctrl-C does, quietly: the manager says what was saved
    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, _stop_quietly)
    init_warp()
    try:
        ev = Evaluator(scene, genomes, trials, device)
        conn.send(("ready", os.getpid()))
        while True:
            job = conn.recv()
            if job is None:
                return
            conn.send(("ok", ev.run(*job).__dict__))
    except (EOFError, KeyboardInterrupt):
        return
    except Exception:  # noqa: BLE001 -- sent to the manager, which re-raises it
        conn.send(("error", traceback.format_exc()))


class _Processes:
    """N spawned worker processes, each talking to the manager over a pipe."""

    def __init__(self, scene: Scene, shard: int, trials: int, devices: list[str]):
        ctx = mp.get_context("spawn")
        self.procs, self.conns = [], []
        for d in devices:
            parent, child = ctx.Pipe()
            p = ctx.Process(target=_process_main, args=(child, scene, shard, trials, d), daemon=True)
            p.start()
            child.close()
            self.procs.append(p)
            self.conns.append(parent)
        self.alive = set(range(len(devices)))
        self.names = [f"process {p.pid} ({d})" for p, d in zip(self.procs, devices, strict=True)]
        for w in range(len(devices)):
            out = self._receive(w)
            if isinstance(out, _Died):
                raise WorkerError(f"worker {w} ({self.names[w]}) died while starting")

    def _receive(self, w: int):
        try:
            kind, payload = self.conns[w].recv()
        except (EOFError, OSError):
            return _Died()
        if kind == "error":
            raise WorkerError(f"worker {w} ({self.names[w]}) failed: {_last_line(payload)}\n{payload}")
        return payload

    def start(self, w: int, job: tuple) -> None:
        try:
            self.conns[w].send(job)
        except (BrokenPipeError, OSError) as exc:
            raise _Died() from exc

    def wait(self, busy: list[int]) -> list[tuple[int, Any]]:
        ready = wait([self.conns[w] for w in busy] + [self.procs[w].sentinel for w in busy])
        done = []
        for w in busy:
            if self.conns[w] in ready:
                done.append((w, self._receive(w)))
            elif self.procs[w].sentinel in ready:
                done.append((w, _Died()))
        return done

    def kill(self, w: int) -> None:
        os.kill(self.procs[w].pid, signal.SIGKILL)

    def close(self) -> None:
        for w in self.alive:
            try:
                self.conns[w].send(None)
            except OSError:
                pass
        for p in self.procs:
            p.join(timeout=10)
            if p.is_alive():
                p.kill()


# -- Ray ---------------------------------------------------------------------------------------
RAY_PROBE_SECONDS = 5.0
"""How long :func:`check_ray_address` waits for the cluster's port to accept a connection."""
RAY_CONNECT_SECONDS = 30.0
"""How long :func:`ray_connect` waits for Ray to connect to a cluster that answers."""


def check_ray_address(address: str) -> None:
    """``--ray``: ``auto``, or ``HOST:PORT`` (``ray://HOST:PORT`` for a Ray client server)
    whose port accepts a TCP connection within :data:`RAY_PROBE_SECONDS`; else a
    :class:`WorkerError` naming the flag (before any work, and before Ray, which would retry for
    minutes, is asked). Also refuses where Ray is not installed."""
    try:
        import ray  # noqa: F401
    except ImportError as exc:
        raise WorkerError("--ray needs Ray: pip install 'warpfish[ray]'") from exc
    if address == "auto":
        return
    where = address.removeprefix("ray://")
    host, sep, port_text = where.rpartition(":")
    host = host.strip("[]")
    if not sep or not host or not port_text.isdigit() or not 0 < int(port_text) < 65536:
        raise WorkerError(
            f"--ray {address!r}: expected auto or HOST:PORT (the head node's address, e.g. 10.0.0.5:6379, as "
            f"`ray start --head` prints it)"
        )
    try:
        with socket.create_connection((host, int(port_text)), timeout=RAY_PROBE_SECONDS):
            pass
    except OSError as exc:
        why = f"no answer within {RAY_PROBE_SECONDS:g} s" if isinstance(exc, TimeoutError) else exc.strerror or exc
        raise WorkerError(
            f"--ray {address}: no Ray cluster answers there ({why}); start one with "
            f"`ray start --head` on that host, or use --ray auto"
        ) from None


def _ray_init(address: str, **kwargs) -> None:
    """``ray.init(address=...)`` given at most :data:`RAY_CONNECT_SECONDS`, its failures as
    one :class:`WorkerError` line naming ``--ray`` (Ray's own log lines are not shown)."""
    import logging
    import tempfile
    import threading

    import ray

    outcome: list[BaseException | None] = []

    def connect() -> None:
        try:
            ray.init(address=address, logging_level="ERROR", log_to_driver=False, **kwargs)
            outcome.append(None)
        except BaseException as exc:  # noqa: BLE001 -- handed to the main thread
            outcome.append(exc)

    quiet = logging.getLogger("ray")
    level = quiet.level
    quiet.setLevel(logging.CRITICAL)  # a failure is reported once, below, as one line
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as log:  # Ray's C++ core logs its retries to fd 2: held back here
        os.dup2(log.fileno(), 2)
        try:
            thread = threading.Thread(target=connect, name="warpfish-ray-init", daemon=True)
            thread.start()
            thread.join(RAY_CONNECT_SECONDS)
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            quiet.setLevel(level)
            log.seek(0)
            said = log.read().decode(errors="replace")
    if outcome and outcome[0] is None and said:  # connected: what Ray said may matter
        sys.stderr.write(said)
        sys.stderr.flush()
    if not outcome:
        raise WorkerError(
            f"--ray {address}: the port answers, but no Ray cluster connected within {RAY_CONNECT_SECONDS:g} s "
            f"(is it a Ray head node's GCS port, as `ray start --head` prints it?)"
        )
    exc = outcome[0]
    if exc is None:
        return
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    if "token" in text.lower():
        text = ("the cluster asks for a token this client lacks, or has token authentication off (see Ray's "
                "token authentication: RAY_AUTH_TOKEN, RAY_AUTH_MODE)")  # fmt: skip
    raise WorkerError(f"--ray {address}: Ray could not connect: {text}") from exc


def ray_connect(address: str, num_cpus: int | None = None) -> bool:
    """Connect to the Ray cluster at ``address`` ("auto": an existing cluster if one is found,
    else a new local one). Returns True when warpfish started the cluster itself (and so
    should shut it down).

    A cluster started here has its dashboard on 127.0.0.1 only (no other host can reach it)
    and token authentication on (``RAY_AUTH_MODE=token`` with a fresh random token), because
    Ray 2.61's GCS and raylet gRPC servers bind every interface whatever the node address: a
    peer without the token is refused. Reaching other hosts takes an address the user gives.
    """
    try:
        import ray
    except ImportError as exc:
        raise WorkerError("--ray needs Ray: pip install 'warpfish[ray]'") from exc

    if ray.is_initialized():
        return False
    if address != "auto":
        check_ray_address(address)
        _ray_init(address)
        return False
    try:
        ray.init(address="auto", logging_level="WARNING", log_to_driver=False)
        return False
    except ConnectionError:
        pass
    os.environ.setdefault("RAY_AUTH_MODE", "token")
    os.environ.setdefault("RAY_AUTH_TOKEN", secrets.token_hex(32))
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    ray.init(
        num_cpus=num_cpus,
        include_dashboard=False,
        dashboard_host="127.0.0.1",
        logging_level="WARNING",
        log_to_driver=False,
    )
    return True


class _ShardActor:
    """A Ray actor holding one warm evaluator."""

    def __init__(self, scene: Scene, genomes: int, trials: int, device: str):
        from .warp_init import init_warp

        init_warp()
        self.evaluator = Evaluator(scene, genomes, trials, device)

    def where(self) -> tuple[int, str]:
        """(process id, Ray node id) of this actor."""
        import ray

        return os.getpid(), ray.get_runtime_context().get_node_id()

    def run(self, genomes, lights, seeds) -> dict:
        return self.evaluator.run(genomes, lights, seeds).__dict__


class _RayActors:
    def __init__(self, scene: Scene, shard: int, trials: int, n: int, device: str, owns_cluster: bool):
        import ray

        self.ray = ray
        self.owns_cluster = owns_cluster
        cuda = device.startswith("cuda")
        actor = ray.remote(num_gpus=1 if cuda else 0, num_cpus=0 if cuda else 1)(_ShardActor)
        dev = "cuda:0" if cuda else "cpu"  # Ray gives each actor its own GPU as cuda:0
        self.actors = [actor.remote(scene, shard, trials, dev) for _ in range(n)]
        where = ray.get([a.where.remote() for a in self.actors])
        self.pids = [p for p, _ in where]
        here = ray.get_runtime_context().get_node_id()
        self.local = [node == here for _, node in where]
        self.alive = set(range(n))
        self.names = [f"Ray actor pid {p} ({dev})" for p in self.pids]
        self.refs: dict[int, Any] = {}

    def start(self, w: int, job: tuple) -> None:
        self.refs[w] = self.actors[w].run.remote(*job)

    def wait(self, busy: list[int]) -> list[tuple[int, Any]]:
        ray = self.ray
        ready, _ = ray.wait([self.refs[w] for w in busy], num_returns=1)
        done = []
        for w in busy:
            if self.refs[w] in ready:
                try:
                    done.append((w, ray.get(self.refs.pop(w))))
                except (ray.exceptions.RayActorError, ray.exceptions.WorkerCrashedError):
                    done.append((w, _Died()))
                except ray.exceptions.RayTaskError as exc:
                    raise WorkerError(f"worker {w} ({self.names[w]}) failed: {_last_line(str(exc))}\n{exc}") from exc
        return done

    def kill(self, w: int) -> None:
        if self.local[w]:  # an actor on this host: a real crash of its process
            os.kill(self.pids[w], signal.SIGKILL)
        else:
            self.ray.kill(self.actors[w], no_restart=True)

    def close(self) -> None:
        for a in self.actors:
            self.ray.kill(a, no_restart=True)
        if self.owns_cluster:
            self.ray.shutdown()


# -- the manager -------------------------------------------------------------------------------
def _scatter(backend, jobs: list[tuple], generation: int) -> tuple[list[dict], list[str]]:
    """Run every job on the backend's live workers; a dead worker's job goes to another one."""
    pending, busy = deque(range(len(jobs))), {}
    results: list[dict | None] = [None] * len(jobs)
    failures: list[str] = []
    kill = _kill_target()
    while pending or busy:
        for w in sorted(backend.alive - busy.keys()):
            if not pending:
                break
            j = pending.popleft()
            try:
                backend.start(w, jobs[j])
            except _Died:
                backend.alive.discard(w)
                pending.appendleft(j)
                failures.append(f"worker {w} ({backend.names[w]}) was gone at the start of shard {j}")
                continue
            busy[w] = j
            if kill == (generation, w):
                backend.kill(w)
        if not busy:
            if pending:
                raise WorkerError(f"generation {generation}: every worker died; {len(pending)} shard(s) left")
            break
        for w, out in backend.wait(sorted(busy)):
            j = busy.pop(w)
            if isinstance(out, _Died):
                backend.alive.discard(w)
                pending.append(j)
                failures.append(f"worker {w} ({backend.names[w]}) died during shard {j}; re-evaluated by another")
            else:
                results[j] = out
    return results, failures


class GenerationEvaluator:
    """Evaluates ``population`` genomes x ``trials`` lights on ``workers`` workers: in this
    process (1), in local processes (> 1), or as Ray actors (``ray`` an address or "auto")."""

    def __init__(
        self, scene: Scene, population: int, trials: int, device: str, workers: int | None = 1, ray: str | None = None
    ):
        self.population, self.trials = int(population), int(trials)
        scene = evolution_scene(scene)  # made (and checked) here once: the workers' is the same scene
        self.per_trial = fish_per_trial(scene)
        owns = ray_connect(ray) if ray else False  # a cluster started here is shut down by close()
        if workers is None:  # Ray: one worker per GPU (CUDA) or per CPU of the cluster
            workers = _cluster_workers(device) if ray else 1
        self.workers = max(1, min(int(workers), self.population))
        self.shard = -(-self.population // self.workers)  # ceil
        self._local: Evaluator | None = None
        self._backend = None
        if ray:
            self._backend = _RayActors(scene, self.shard, self.trials, self.workers, device, owns)
        elif self.workers == 1:
            self._local = Evaluator(scene, self.population, self.trials, device)
        else:
            self._backend = _Processes(scene, self.shard, self.trials, _devices(device, self.workers))

    @property
    def live_workers(self) -> int:
        return 1 if self._backend is None else len(self._backend.alive)

    def evaluate(self, genomes: np.ndarray, trials: Trials | LightPaths, seed: int, generation: int) -> Evaluation:
        """Genomes [P, G]; ``trials`` the ``trials`` trials (:class:`~warpfish.trials.Trials`: the
        lights and, in a scene with tanks, the tanks; or the lights alone,
        :class:`~warpfish.lights.LightPaths`), the same for every genome."""
        P, K = self.population, self.trials * self.per_trial
        seeds = fish_seeds(seed, generation, np.arange(P), K)
        fish_lights = trials.tile(P)
        if self._local is not None:
            return Evaluation(self._local.run(genomes, fish_lights, seeds))
        jobs = []
        for w in range(self.workers):
            sl = np.arange(w * self.shard, (w + 1) * self.shard).clip(max=P - 1)  # last shard padded
            fish = (sl[:, None] * K + np.arange(K)).ravel()
            jobs.append((genomes[sl], fish_lights[fish], seeds[fish]))
        parts, failures = _scatter(self._backend, jobs, generation)
        return Evaluation(_merge([EpisodeResult(**d) for d in parts], P * K), failures)

    def close(self) -> None:
        if self._backend is not None:
            self._backend.close()
            self._backend = None

    def __enter__(self) -> GenerationEvaluator:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _cluster_workers(device: str) -> int:
    import ray

    res = ray.cluster_resources()
    return int(res.get("GPU" if device.startswith("cuda") else "CPU", 1))


def _devices(device: str, n: int) -> list[str]:
    """Worker devices: the CPU for every worker, or the GPUs in turn (cuda:0, cuda:1, ...)."""
    if not device.startswith("cuda"):
        return [device] * n
    import warp as wp

    count = max(1, wp.get_cuda_device_count())
    return [f"cuda:{i % count}" for i in range(n)]
