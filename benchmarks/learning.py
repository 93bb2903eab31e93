"""Learning to swim to the light, over seeds and against baselines, per scene and device.

    python benchmarks/learning.py --scenes light_seek.toml --seeds 0 1 2 3 4 --out runs/learning
    python benchmarks/learning.py --scenes light_seek.toml light_around.toml light_moving.toml \\
        --seeds 0 1 2 3 4 --device cuda --out runs/learning_gpu --figure docs/learning_gpu.png

For every scene: one ``warpfish evolve`` per seed (the scene as shipped; on CUDA with the
scene's ``[gpu]`` settings, as the ``evolve`` command runs it), then

- a table row per seed: the champion's held-out success (share of the 20 held-out lights its
  eye came within one body length of), the share it *arrived* at (within a quarter body
  length), its median closest approach and median follow distance (mean eye-to-light distance
  over the episode's second half: how closely it follows a moving light), both in body lengths,
  its validation fitness, generations, wall time of the whole run and of its generations alone
  (the difference is start-up, kernel compilation or loading, champion choice and figures);
  then the median and the range over seeds;
- the baselines on the same held-out lights: the brainless straight swimmer (the gait that
  swims farthest straight ahead, no steering), random genomes of the scene's network (median
  and best of ``--random``), and the hand-written reactive controller (the gait biased by the
  light's bearing, tuned on the validation lights): :mod:`warpfish.baselines`;
- in a scene with tanks (obstacle_seek.toml) also each champion's collisions on the held-out
  trials: the share of episodes in which it touched a post or a wall (*collided*), and the
  median share of an episode spent touching one (*contact*); and a fourth baseline, the
  champion of light_seek.toml (``--blind``: a finished run's directory; by default seed 0 of
  light_seek.toml is evolved into ``OUT/light_seek/seed0``, or reused from there) in this scene's
  network with its rays' weights 0 (:func:`warpfish.baselines.embed_genome`): a light seeker
  blind to the posts;
- in a school scene (school.toml: tanks of fish sharing a genome, a predator in each) each
  seed's champion in the held-out tanks: its survival (the fitness: 1 - the catches per fish),
  the share of tanks whose school ends milling or polarised with the median nearest-neighbour
  distance within 0.5-2 body lengths (*schooled*, :func:`warpfish.school.schooled`), the end
  states and the median end P, M and NND; beside random genomes of the scene's network and the
  Couzin zone controller tuned on the validation tanks (:func:`warpfish.baselines.tune_couzin`);
  no learning curves;
- learning curves (``--figure``): held-out success of every ``--curve-every``-th generation's
  best genome against generations and against wall time, the seeds as a band (range) around
  their median, the baselines as lines.

A run directory that already holds a finished run (``best.npz``) is reused, not run again
(``--fresh`` runs it again). Results: ``OUT/learning.md`` (the tables) and ``OUT/learning.json``.
"""

from __future__ import annotations

import argparse
import datetime
import json
import shutil
import time
from pathlib import Path

import numpy as np
import warp as wp

import warpfish
from warpfish.baselines import (
    best_straight_gait,
    controller_scene,
    embed_genome,
    gait_genome,
    random_genomes,
    tune_reactive,
)
from warpfish.brain import BrainConfig
from warpfish.checkpoint import load_checkpoint, load_genome
from warpfish.evolve import evolve, scene_for_device
from warpfish.heldout import evaluate_held_out
from warpfish.tank import uses_tanks
from warpfish.warp_init import init_warp


def run_seed(scene, seed: int, device: str, out: Path, workers: int | None, fresh: bool) -> dict:
    """One evolution (or the finished one already in ``out``): its figures, as a dict."""
    if fresh and out.exists():
        shutil.rmtree(out)
    if not (out / "best.npz").exists():
        if out.exists():
            shutil.rmtree(out)  # an unfinished run of an earlier call
        t0 = time.perf_counter()
        evolve(scene, out, device=device, seed=seed, workers=workers, progress=False)
        (out / "timing.json").write_text(json.dumps({"wall_s": time.perf_counter() - t0}))
    ck = load_checkpoint(out / "checkpoint.npz")
    rows = ck["log"]
    best = load_genome(out / "best.npz")
    run_scene = warpfish.scene_from_dict(best["scene"], str(out / "best.npz"))
    held = evaluate_held_out(run_scene, best["genome"], device)
    # the wall time of the call that ran it (nan for a run made otherwise, with no timing.json)
    timing = json.loads((out / "timing.json").read_text()) if (out / "timing.json").exists() else {"wall_s": np.nan}
    return {
        "seed": seed,
        **collision_figures(held, 0),
        "success": float(held.success[0]),
        "arrival": float(held.arrival[0]),
        "closest": float(np.median(held.closest[0])),
        "follow": float(np.median(held.follow[0])),
        "validation": float(best["fitness"]),
        "generations": len(rows),
        "wall_s": float(timing["wall_s"]),
        "generations_s": float(sum(r["wall_s"] for r in rows)),
        "history": ck["history"],
        "gen_wall": np.cumsum([r["wall_s"] for r in rows]).tolist(),
        "run_scene": run_scene,
    }


def school_figures(result, i: int) -> dict:
    """Genome ``i``'s figures in the held-out tanks (see the module doc)."""
    from warpfish.school import schooled

    P, M, nnd = result.end()
    states = result.end_state()[i]
    return {
        "survival": float(np.mean(result.survival[i])),
        "schooled": float(schooled(result)[i].mean()),
        "states": {k: int((states == k).sum()) for k in ("swarm", "milling", "polarised", "transitional")},
        "P": float(np.median(P[i])),
        "M": float(np.median(M[i])),
        "nnd": float(np.median(nnd[i])),
    }


def run_school_seed(scene, seed: int, device: str, out: Path, workers: int | None, fresh: bool) -> dict:
    """One evolution of a school scene (or the finished one in ``out``): its figures."""
    from warpfish.school import evaluate_school

    if fresh and out.exists():
        shutil.rmtree(out)
    if not (out / "best.npz").exists():
        if out.exists():
            shutil.rmtree(out)
        t0 = time.perf_counter()
        evolve(scene, out, device=device, seed=seed, workers=workers, progress=False)
        (out / "timing.json").write_text(json.dumps({"wall_s": time.perf_counter() - t0}))
    rows = load_checkpoint(out / "checkpoint.npz")["log"]
    best = load_genome(out / "best.npz")
    run_scene = warpfish.scene_from_dict(best["scene"], str(out / "best.npz"))
    result = evaluate_school(run_scene, best["genome"], device)
    timing = json.loads((out / "timing.json").read_text()) if (out / "timing.json").exists() else {"wall_s": np.nan}
    return {"seed": seed, **school_figures(result, 0), "validation": float(best["fitness"]), "generations": len(rows),
            "wall_s": float(timing["wall_s"]), "generations_s": float(sum(r["wall_s"] for r in rows))}  # fmt: skip


def school_baselines(scene, device: str, n_random: int) -> dict:
    """Random genomes (median and best) and the tuned zone controller in the held-out tanks."""
    from warpfish.baselines import couzin_genome, couzin_scene, tune_couzin
    from warpfish.school import evaluate_school

    zones, fit = tune_couzin(scene, device)
    ctrl = couzin_scene(scene)
    zone = evaluate_school(ctrl, couzin_genome(BrainConfig.from_scene(ctrl), zones), device)
    rand = evaluate_school(scene, random_genomes(scene, n_random), device)
    survival = rand.survival.mean(axis=1)
    best = int(np.argmax(survival))
    return {
        "couzin": {"zones": {k: v for k, v in zones.__dict__.items() if k != "gait"}, "validation": fit,
                   **school_figures(zone, 0)},
        "random": {"n": n_random, "survival_median": float(np.median(survival)),
                   "best": school_figures(rand, best),
                   "schooled_median": float(np.median([school_figures(rand, i)["schooled"] for i in range(n_random)]))},
    }  # fmt: skip


def school_table(name: str, runs: list[dict], base: dict, device: str) -> str:
    """The markdown table of a school scene: seeds, their median and range, the baselines."""
    pct = lambda x: f"{100 * x:.0f} %"  # noqa: E731

    def states(d: dict) -> str:
        return ", ".join(f"{v} {k}" for k, v in d.items() if v)

    lines = [
        f"**{name}** ({device})",
        "",
        "| run | survival | schooled | end states (of the held-out tanks) | end P | end M | end NND (BL) "
        "| validation fitness | generations | wall (s) | generations (s) |",
        "| --- | ---: | ---: | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for r in runs:
        lines.append(f"| seed {r['seed']} | {r['survival']:.3f} | {pct(r['schooled'])} | {states(r['states'])} | "
                     f"{r['P']:.2f} | {r['M']:.2f} | {r['nnd']:.2f} | {r['validation']:.3f} | {r['generations']} | "
                     f"{r['wall_s']:.0f} | {r['generations_s']:.0f} |")  # fmt: skip
    keys = ("survival", "schooled", "P", "M", "nnd", "validation", "wall_s", "generations_s")
    for label, fn in (("median", np.median), ("min", np.min), ("max", np.max)):
        v = {k: fn([r[k] for r in runs]) for k in keys}
        lines.append(f"| **{label}** over {len(runs)} seeds | {v['survival']:.3f} | {pct(v['schooled'])} | | "
                     f"{v['P']:.2f} | {v['M']:.2f} | {v['nnd']:.2f} | {v['validation']:.3f} | | {v['wall_s']:.0f} | "
                     f"{v['generations_s']:.0f} |")  # fmt: skip
    c, rn = base["couzin"], base["random"]
    z = c["zones"]
    b = rn["best"]
    lines += [
        f"| baseline: Couzin zones (repulsion {z['repulsion']:g} of the range, repel {z['repel']:g}, attract "
        f"{z['attract']:g}, align {z['align']:g}, flee {z['flee']:g}) | {c['survival']:.3f} | {pct(c['schooled'])} | "
        f"{states(c['states'])} | {c['P']:.2f} | {c['M']:.2f} | {c['nnd']:.2f} | {c['validation']:.3f} | | | |",
        f"| baseline: {rn['n']} random genomes, median / best | {rn['survival_median']:.3f} / {b['survival']:.3f} | "
        f"{pct(rn['schooled_median'])} / {pct(b['schooled'])} | (best) {states(b['states'])} | {b['P']:.2f} | "
        f"{b['M']:.2f} | {b['nnd']:.2f} | | | | |",
    ]
    return "\n".join(lines)


def collision_figures(held, i: int) -> dict:
    """Genome ``i``'s collisions on the held-out trials (none without tanks): the share of
    episodes with one, the median share of an episode in contact, the median count."""
    if held.collisions is None:
        return {}
    return {
        "collided": float((held.collisions[i] > 0).mean()),
        "contact": float(np.median(held.contact[i])),
        "collisions": float(np.median(held.collisions[i])),
    }


def blind_champion(scene, device: str, run: Path | None, out: Path, workers: int | None) -> np.ndarray:
    """light_seek.toml's champion (``run``'s, or seed 0's evolved into ``out`` if not there) as
    a genome of ``scene``'s network, its extra inputs' weights 0."""
    if run is None:
        run = out
        if not (run / "best.npz").exists():
            light_seek = scene_for_device(warpfish.load_scene("light_seek.toml"), device)
            run_seed(light_seek, 0, device, run, workers, fresh=False)
    best = load_genome(run / "best.npz")
    source = BrainConfig.from_scene(warpfish.scene_from_dict(best["scene"], str(run / "best.npz")))
    return embed_genome(best["genome"], source, BrainConfig.from_scene(scene))


def curve(run: dict, device: str, every: int) -> tuple[list[int], list[float]]:
    """Held-out success of every ``every``-th generation's best genome (and the last's)."""
    hist = run["history"]
    gens = sorted(set(range(0, len(hist), every)) | {len(hist) - 1})
    held = evaluate_held_out(run["run_scene"], hist[gens], device)
    return gens, held.success.tolist()


def baselines(scene, device: str, n_random: int, blind: np.ndarray | None = None) -> dict:
    """The three baselines on the held-out lights (see the module doc), and with ``blind`` (a
    genome of the scene's network) a fourth."""
    ctrl = controller_scene(scene)
    config = BrainConfig.from_scene(ctrl)
    straight, dist = best_straight_gait(scene, device)
    reactive, fit = tune_reactive(scene, device)
    designed = evaluate_held_out(ctrl, np.stack([gait_genome(config, straight), gait_genome(config, reactive)]), device)
    rand = evaluate_held_out(scene, random_genomes(scene, n_random), device)

    def figures(held, i: int) -> dict:
        return {
            "success": float(held.success[i]),
            "arrival": float(held.arrival[i]),
            "closest": float(np.median(held.closest[i])),
            "follow": float(np.median(held.follow[i])),
            **collision_figures(held, i),
        }

    extra = {}
    if blind is not None:
        extra["blind"] = figures(evaluate_held_out(scene, blind[None], device), 0)
    return {
        **extra,
        "straight": {"gait": straight.__dict__, "distance_m": dist, **figures(designed, 0)},
        "reactive": {"gait": reactive.__dict__, "validation": fit, **figures(designed, 1)},
        "random": {"n": n_random, "success_median": float(np.median(rand.success)),
                   "success_best": float(rand.success.max()),
                   "arrival_median": float(np.median(rand.arrival)),
                   "closest_median": float(np.median(np.median(rand.closest, axis=1))),
                   "follow_median": float(np.median(np.median(rand.follow, axis=1)))},
    }  # fmt: skip


def table(name: str, runs: list[dict], base: dict, device: str) -> str:
    """The markdown table of one scene: seeds, their median and range, the baselines (with the
    collision columns in a scene with tanks)."""
    pct = lambda x: f"{100 * x:.0f} %"  # noqa: E731
    tanks = "collided" in runs[0]
    head = " collided | contact |" if tanks else ""
    lines = [
        f"**{name}** ({device})",
        "",
        f"| run | held-out success | arrived | closest (BL) | follow (BL) |{head} validation fitness | generations "
        "| wall (s) | generations (s) |",
        "| --- | ---: | ---: | ---: | ---: |" + (" ---: | ---: |" if tanks else "") + " ---: | ---: | ---: | ---: |",
    ]

    def hits(r: dict) -> str:
        return f" {pct(r['collided'])} | {pct(r['contact'])} |" if tanks else ""

    for r in runs:
        lines.append(f"| seed {r['seed']} | {pct(r['success'])} | {pct(r['arrival'])} | {r['closest']:.2f} | "
                     f"{r['follow']:.2f} |{hits(r)} {r['validation']:.3f} | {r['generations']} | {r['wall_s']:.0f} | "
                     f"{r['generations_s']:.0f} |")  # fmt: skip
    keys = ("success", "arrival", "closest", "follow", "validation", "wall_s", "generations_s")
    keys += ("collided", "contact") if tanks else ()
    for label, fn in (("median", np.median), ("min", np.min), ("max", np.max)):
        v = {k: fn([r[k] for r in runs]) for k in keys}
        lines.append(f"| **{label}** over {len(runs)} seeds | {pct(v['success'])} | {pct(v['arrival'])} | "
                     f"{v['closest']:.2f} | {v['follow']:.2f} |{hits(v)} {v['validation']:.3f} | | {v['wall_s']:.0f} | "
                     f"{v['generations_s']:.0f} |")  # fmt: skip
    s, rc, rn = base["straight"], base["reactive"], base["random"]

    def gait(g: dict) -> str:
        return f"{g['frequency']:g} Hz, lag {g['phase_lag']:g}, gain {g['gain']:g}"

    def cells(b: dict) -> str:
        return f"{pct(b['success'])} | {pct(b['arrival'])} | {b['closest']:.2f} | {b['follow']:.2f} |{hits(b)}"

    pad = " | |" if tanks else ""
    avoid = f", avoid {rc['gait']['avoid']:g}" if rc["gait"].get("avoid") else ""
    lines += [
        f"| baseline: straight swimmer ({gait(s['gait'])}; {s['distance_m']:.2f} m in one episode) "
        f"| {cells(s)} | | | |",
        f"| baseline: {rn['n']} random genomes, median / best | {pct(rn['success_median'])} / "
        f"{pct(rn['success_best'])} | {pct(rn['arrival_median'])} | {rn['closest_median']:.2f} | "
        f"{rn['follow_median']:.2f} |{pad} | | | |",
        f"| baseline: reactive controller ({gait(rc['gait'])}, steer {rc['gait']['steer']:g}{avoid}) "
        f"| {cells(rc)} {rc['validation']:.3f} | | | |",
    ]
    if "blind" in base:
        lines.append(f"| baseline: light_seek's champion (no range sense) | {cells(base['blind'])} | | | |")
    return "\n".join(lines)


def figure(results: dict, path: Path, device: str) -> None:
    """Held-out success against generations and wall time, per scene (rows)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(results)
    fig, axes = plt.subplots(len(names), 2, figsize=(11, 3.6 * len(names)), squeeze=False)
    for row, name in zip(axes, names, strict=True):
        res = results[name]
        gens = res["curves"][0]["generations"]
        succ = np.array([c["success"] for c in res["curves"]]) * 100
        walls = np.array([[r["gen_wall"][g] for g in gens] for r in res["runs"]])
        axes_x = ((row[0], np.asarray(gens) + 1, "generations"),
                  (row[1], np.median(walls, axis=0), "wall time, generations (s, median)"))  # fmt: skip
        for ax, x, label in axes_x:
            ax.fill_between(x, succ.min(axis=0), succ.max(axis=0), alpha=0.25, label=f"{len(succ)} seeds (range)")
            ax.plot(x, np.median(succ, axis=0), lw=2, label="median over seeds")
            b = res["baselines"]
            for key, style, text in (("reactive", "--", "reactive controller (designed)"),
                                     ("straight", ":", "straight swimmer (no brain)")):  # fmt: skip
                ax.axhline(100 * b[key]["success"], ls=style, color="k", lw=1, label=text)
            ax.axhline(
                100 * b["random"]["success_median"], ls="-.", color="grey", lw=1, label="random genomes (median)"
            )
            ax.set_xlabel(label)
            ax.set_ylabel("held-out lights reached (%)")
            ax.set_ylim(0, 102)
            ax.grid(alpha=0.3)
            ax.set_title(f"{name}, {device}")
        row[0].legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenes", nargs="+", default=["light_seek.toml"])
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    p.add_argument("--device", default="cpu")
    p.add_argument("--workers", type=int, default=None, help="evaluation workers (default: as warpfish evolve)")
    p.add_argument("--out", default="runs/learning")
    p.add_argument("--random", type=int, default=32, help="random genomes of the baseline")
    p.add_argument("--curve-every", type=int, default=3, help="held-out success of every N-th generation's best")
    p.add_argument("--figure", default=None, help="write the learning curves here (PNG)")
    p.add_argument("--fresh", action="store_true", help="run every seed again, even if its run is there")
    p.add_argument(
        "--blind",
        default=None,
        help="a finished light_seek run: its champion is the tank scenes' "
        "fourth baseline (default: seed 0 of light_seek.toml, evolved into OUT/light_seek/seed0)",
    )
    p.add_argument(
        "--replot",
        metavar="JSON",
        nargs="+",
        help="only draw --figure from earlier runs' learning.json (several: their scenes one below the other)",
    )
    args = p.parse_args()
    if args.replot:
        parts = [json.loads(Path(f).read_text()) for f in args.replot]
        scenes = {name: res for data in parts for name, res in data["scenes"].items()}
        figure(scenes, Path(args.figure), parts[0]["date"].split(", ", 1)[1])
        print(f"wrote {args.figure}")
        return
    init_warp()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    device_name = wp.get_device(args.device).name if args.device.startswith("cuda") else "cpu"
    stamp = f"{datetime.date.today().isoformat()}, {device_name}"
    results, texts = {}, []
    for scene_name in args.scenes:
        scene = scene_for_device(warpfish.load_scene(scene_name), args.device)
        stem = Path(scene_name).stem
        e = scene.evolution
        name = (f"{stem}: {e.strategy}, {e.population} x {e.trials}, {e.generations} generations, "
                f"{e.episode_seconds:g} s episodes, fitness {e.fitness}")  # fmt: skip
        if scene.predator.enabled:
            runs = [run_school_seed(scene, s, args.device, out / stem / f"seed{s}", args.workers, args.fresh)
                    for s in args.seeds]  # fmt: skip
            base = school_baselines(scene, args.device, args.random)
            texts.append(school_table(name, runs, base, stamp))
            print(texts[-1], "\n", flush=True)
            results[stem] = {"runs": runs, "baselines": base, "title": name, "school": True}
            (out / "learning.md").write_text("\n\n".join(texts) + "\n")
            (out / "learning.json").write_text(json.dumps({"date": stamp, "device": args.device, "scenes": results},
                                                          indent=1))  # fmt: skip
            continue
        runs = [run_seed(scene, s, args.device, out / stem / f"seed{s}", args.workers, args.fresh) for s in args.seeds]
        curves = []
        for r in runs:
            gens, succ = curve(r, args.device, args.curve_every)
            curves.append({"seed": r["seed"], "generations": gens, "success": succ})
        blind = None
        if uses_tanks(scene):
            blind = blind_champion(scene, args.device, Path(args.blind) if args.blind else None,
                                   out / "light_seek" / "seed0", args.workers)  # fmt: skip
        base = baselines(scene, args.device, args.random, blind)
        texts.append(table(name, runs, base, stamp))
        print(texts[-1], "\n", flush=True)
        for r in runs:
            r.pop("history")
            r.pop("run_scene")
        results[stem] = {"runs": runs, "curves": curves, "baselines": base, "title": name}
        (out / "learning.md").write_text("\n\n".join(texts) + "\n")  # after every scene: a cut-off call keeps it
        data = {"date": stamp, "device": args.device, "scenes": results}
        (out / "learning.json").write_text(json.dumps(data, indent=1))
    curves = {k: v for k, v in results.items() if not v.get("school")}
    if args.figure and curves:
        figure(curves, Path(args.figure), device_name)
        print(f"wrote {args.figure}")


if __name__ == "__main__":
    main()
