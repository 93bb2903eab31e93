"""How fast the fish can turn, swim forward and swim backward in a scene's water: the envelope
that any brain works within.

    python benchmarks/turning.py [--scene light_around.toml] [--generations 30] [--harmonics 1 3]

For each objective, CMA-ES (the ``cmaes`` library, 32 candidates a generation) searches open-loop
gaits: every muscle pair ``k`` gets ``u_k(t) = tanh(b_k + sum_h a_kh sin(h w t) + c_kh cos(h w t))``,
``h = 1..H`` harmonics of a clock of 0.5-4 Hz (one more gene), the muscles' rest lengths
``L0 (1 +- alpha u_k)`` as the brain sets them (``[brain] amplitude``). With one harmonic this is
what the scenes' networks can play when the light's reading holds still (their outputs are
tanh of a bias and of the clock's sin and cos); more harmonics allow any periodic waveform (a
quick stroke and a slow return, say). The objectives, measured between 1 s and 4 s of a 4 s
run (a beat-averaged heading and position, so the beat's own wagging cancels):

- ``yaw``: the steady turning rate |d heading / dt| (degrees/s), reported with the speed and
  the turning radius at that rate;
- ``forward`` / ``backward``: the speed along (against) the heading (cm/s).

The best of each search is a lower bound on what the body can do and, as the search
converges (the table shows the best of the first and the last generations), an estimate of it.
"""

from __future__ import annotations

import argparse
import datetime

import cmaes
import numpy as np

import warpfish
from warpfish.evaluate import evolution_scene
from warpfish.fish import build_model
from warpfish.geometry import quat_rotate
from warpfish.solver import JointLoopSolver
from warpfish.warp_init import init_warp

SECONDS = 4.0
CONTROL_DT = 0.02  # s, the scenes' 50 Hz control rate
POPULATION = 32


class Gaits:
    """Open-loop runs of ``POPULATION`` fish of ``scene``, each with its own waveform genes."""

    def __init__(self, scene, harmonics: int):
        self.scene = evolution_scene(scene)
        self.harmonics = harmonics
        self.model = build_model(self.scene, "cpu")
        self.solver = JointLoopSolver.from_section(self.model, self.scene.solver)
        d = self.model.description
        self.head = list(d.head)
        self.L0 = np.asarray(d.muscle_natural_length)
        self.pair, self.sign = np.asarray(d.muscle_pair), np.asarray(d.muscle_sign)
        self.pairs = int(self.pair.max()) + 1
        self.initial = self.model.state(POPULATION)

    @property
    def genes(self) -> int:
        return self.pairs * (1 + 2 * self.harmonics) + 1

    def run(self, genes: np.ndarray) -> dict[str, np.ndarray]:
        """Yaw rate (rad/s, + left), speed (m/s) and speed along the heading (m/s) of each fish."""
        P, H = POPULATION, self.harmonics
        state, control = self.model.state(POPULATION), self.model.control(POPULATION)
        state.assign(self.initial)
        f = 0.5 + 3.5 / (1.0 + np.exp(-genes[:, -1]))
        A = genes[:, :-1].reshape(P, self.pairs, 1 + 2 * H)
        dt, sub = self.scene.solver.dt, int(round(CONTROL_DT / self.scene.solver.dt))
        alpha = self.scene.brain.amplitude
        heading, position = [], []
        for step in range(int(round(SECONDS / CONTROL_DT))):
            q = state.world_poses()
            ax = quat_rotate(q[:, self.head, 3:], np.array([1.0, 0.0, 0.0])).sum(axis=1)
            heading.append(-ax[:, :2] / np.linalg.norm(ax[:, :2], axis=1, keepdims=True))
            position.append(q[:, self.head, :2].mean(axis=1))
            w = 2 * np.pi * f * step * CONTROL_DT
            feats = np.stack([np.ones(P)] + [fn(h * w) for h in range(1, H + 1) for fn in (np.sin, np.cos)], axis=1)
            u = np.tanh((A * feats[:, None, :]).sum(axis=-1))
            rest = self.L0[None] * (1.0 + alpha * self.sign[None] * u[:, self.pair])
            control.muscle_rest_length.assign(rest.astype(np.float32))
            self.solver.simulate(state, state, control, dt, sub)
        h, p = np.stack(heading), np.stack(position)  # [T, P, 2]
        yaw = np.unwrap(np.arctan2(h[..., 1], h[..., 0]), axis=0)
        beat = int(round(1.0 / CONTROL_DT))  # 1 s windows: the beat averages out (f >= 0.5 Hz: 1/2 beat at least)
        a, b = slice(beat, 2 * beat), slice(len(h) - beat, len(h))
        span = (len(h) - 2 * beat) * CONTROL_DT  # between the windows' centres, 1.5 s and 3.5 s
        mean_heading = h[beat:].mean(axis=0)
        mean_heading /= np.linalg.norm(mean_heading, axis=1, keepdims=True)
        velocity = (p[b].mean(axis=0) - p[a].mean(axis=0)) / span
        return {
            "yaw": (yaw[b].mean(axis=0) - yaw[a].mean(axis=0)) / span,
            "speed": np.linalg.norm(velocity, axis=1),
            "along": (velocity * mean_heading).sum(axis=1),
        }


def search(gaits: Gaits, objective: str, generations: int, seed: int) -> tuple[dict, dict]:
    """CMA-ES on ``objective``; the measures of the best gait of the first and last generation."""
    score = {"yaw": lambda m: np.abs(m["yaw"]), "forward": lambda m: m["along"], "backward": lambda m: -m["along"]}
    opt = cmaes.CMA(mean=np.zeros(gaits.genes), sigma=1.5, population_size=POPULATION, seed=seed)
    first = last = None
    for g in range(generations):
        x = np.stack([opt.ask() for _ in range(POPULATION)])
        m = gaits.run(x)
        s = score[objective](m)
        opt.tell([(xi, -si) for xi, si in zip(x, s, strict=True)])
        i = int(np.argmax(s))
        best = {k: float(v[i]) for k, v in m.items()}
        first = best if g == 0 else first
        last = best
    return first, last


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scene", default="light_around.toml")
    p.add_argument("--generations", type=int, default=30)
    p.add_argument("--harmonics", type=int, nargs="+", default=[1, 3])
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    init_warp()
    scene = warpfish.load_scene(args.scene)
    print(f"{args.scene}, open-loop gaits, CMA-ES {POPULATION} x {args.generations} generations, "
          f"{datetime.date.today().isoformat()}, cpu\n")  # fmt: skip
    print("| objective | harmonics | best, first generation | best, last generation | yaw (deg/s) | speed (cm/s) "
          "| along the heading (cm/s) | turning radius (m) |")  # fmt: skip
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    units = {"yaw": ("deg/s", lambda m: np.degrees(abs(m["yaw"]))), "forward": ("cm/s", lambda m: 100 * m["along"]),
             "backward": ("cm/s", lambda m: -100 * m["along"])}  # fmt: skip
    for harmonics in args.harmonics:
        gaits = Gaits(scene, harmonics)
        for objective in ("yaw", "forward", "backward"):
            first, last = search(gaits, objective, args.generations, args.seed)
            unit, value = units[objective]
            radius = last["speed"] / max(abs(last["yaw"]), 1e-9)
            print(f"| {objective} | {harmonics} | {value(first):.1f} {unit} | {value(last):.1f} {unit} | "
                  f"{np.degrees(last['yaw']):.1f} | {100 * last['speed']:.1f} | {100 * last['along']:.1f} | "
                  f"{radius:.2f} |", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
