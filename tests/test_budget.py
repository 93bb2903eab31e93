"""The memory estimates that every command checks before its work (``warpfish.budget``): the
bytes a fish keeps are the arrays warpfish allocates for it, and a need beyond what is
available is refused naming its largest part and what lowers it."""

from __future__ import annotations

import pytest
import warp as wp

import warpfish
from warpfish.brain import BrainConfig
from warpfish.budget import Need, episode_fish_bytes, evolution_need, replay_need, simulate_fish_bytes
from warpfish.errors import UsageError
from warpfish.evaluate import Evaluator
from warpfish.lights import arc_count
from warpfish.simulate import OpenLoopRun


def _per_fish(objs, n: int, genomes: int) -> float:
    """Bytes of the arrays of ``objs`` whose first dimension is the fish (or the genome) count,
    per fish (what ``benchmarks/memory.py`` counts)."""
    total = 0
    for obj in objs:
        for a in vars(obj).values():
            if isinstance(a, wp.array) and a.shape[0] in (n, genomes):
                total += a.capacity
    return total / n


def test_a_simulated_fish_takes_what_the_estimate_says():
    scene = warpfish.load_scene("fukumoto2009.toml")
    n = 16
    run = OpenLoopRun(warpfish.build_model(scene, "cpu"), scene, fish_count=n)
    counted = _per_fish([run.state, run.control, run.drive], n, -1)
    assert counted == simulate_fish_bytes(12, 8) == 692


@pytest.mark.parametrize(
    ("name", "brain"),
    [
        ("light_seek.toml", {}),
        ("light_seek.toml", {"hidden": [12], "proprioception": "hinges", "recurrence": "elman"}),
        ("light_chase.toml", {}),  # a turning light: a path of 8 arcs a fish
    ],
)
def test_an_episode_fish_takes_what_the_estimate_says(name, brain):
    scene = warpfish.load_scene(name)
    if brain:
        scene = scene.replace("brain", **brain)
    genomes, trials = 6, 4
    ev = Evaluator(scene, genomes, trials, "cpu")
    n = genomes * trials
    counted = _per_fish([ev.state, ev.initial, ev.control, ev.brain], n, genomes)
    config = BrainConfig.from_scene(scene)
    context = config.hidden[0] if config.hidden else 1
    arcs = arc_count(scene)
    assert arcs == (8 if name == "light_chase.toml" else 1)
    estimate = episode_fish_bytes(12, 8, config.genome_size, max(config.layer_sizes), context, trials, arcs)
    assert counted == pytest.approx(estimate, rel=1e-12)


def test_a_need_beyond_what_is_available_names_its_largest_part():
    need = Need("doing it").add("the small part", 1e6, lower="less of it").add("the big part", 3e9, lower="fewer")
    need.check(host_have=int(4e9))  # fits
    with pytest.raises(UsageError) as info:
        need.check(host_have=int(2e9))
    assert str(info.value) == (
        "doing it needs about 3.0 GB of memory, more than the 2.0 GB available; the largest part, the big part, "
        "is 3.0 GB: fewer"
    )
    gpu = Need("on the card", "cuda:0").add("fish", 1e6, 5e9, "fewer fish")
    with pytest.raises(UsageError, match=r"needs about 5.0 GB of cuda:0 memory, more than the 1.0 GB"):
        gpu.check(host_have=int(1e12), device_have=int(1e9))


def test_the_evolution_need_grows_with_what_sizes_it():
    """Each part with the key that sizes it: fish with population x trials, CMA-ES's state with
    the genome squared (separable: linearly), the record with the generations, the replay with
    the held-out lights and the episode."""
    scene = warpfish.load_scene("light_seek.toml")
    base = evolution_need(scene, "cpu", 1).host
    assert base < 50e6  # the shipped scene: tens of MB
    wide = scene.replace("brain", hidden=[2000])
    G = BrainConfig.from_scene(wide).genome_size
    full, sep = evolution_need(wide, "cpu", 1), evolution_need(wide.replace("evolution", separable=True), "cpu", 1)
    assert full.host > 6 * G**2 * 8 > 100 * sep.host
    longer = evolution_need(scene.replace("evolution", generations=3000), "cpu", 1).host
    more_generations, genes = 3000 - scene.evolution.generations, BrainConfig.from_scene(scene).genome_size
    assert longer - base == pytest.approx(more_generations * (3000 + 12 * genes), rel=1e-9)
    assert evolution_need(scene, "cpu", 4).host - base == pytest.approx(4 * 300e6)
    more = replay_need(scene.replace("light", held_out=200)).host
    assert more == pytest.approx(10 * replay_need(scene).host, rel=1e-9)
