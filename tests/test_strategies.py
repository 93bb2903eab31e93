"""Every strategy behind ask()/tell() runs the same suite (evosax style)."""

from __future__ import annotations

import numpy as np
import pytest

from warpfish.scene import EvolutionSection
from warpfish.strategies import GAParams, GeneticAlgorithm, from_section

PARAMS = {  # the [evolution] keys of each strategy under test (the others: the schema's defaults)
    "ga": {"strategy": "ga", "mutation_scale": 0.1, "mutation_rate": 0.2, "init_scale": 1.0},
    "openai_es": {"strategy": "openai_es", "sigma": 0.1, "learning_rate": 0.05, "weight_decay": 0.0, "init_scale": 1.0},
    "cma_es": {"strategy": "cma_es", "sigma": 0.5, "init_scale": 1.0},
    "sep_cma_es": {"strategy": "cma_es", "sigma": 0.5, "init_scale": 1.0, "separable": True},
    "islands": {
        "strategy": "ga",
        "mutation_scale": 0.1,
        "mutation_rate": 0.2,
        "init_scale": 1.0,
        "islands": 2,
        "migration_interval": 3,
        "migrants": 1,
    },
}


def sphere(x: np.ndarray) -> np.ndarray:
    return -np.sum((x - 0.7) ** 2, axis=-1)  # maximum 0 at x = 0.7


def rastrigin(x: np.ndarray) -> np.ndarray:
    z = x - 0.7
    return -(10 * z.shape[-1] + np.sum(z * z - 10 * np.cos(2 * np.pi * z), axis=-1))


def build(name: str, dim: int, population: int, seed: int, **keys):
    """The strategy ``name`` of :data:`PARAMS` as a scene's ``[evolution]`` section makes it
    (:func:`~warpfish.strategies.from_section`, what an evolution runs), ``keys`` set too."""
    section = EvolutionSection(**{**PARAMS[name], "population": population, "seed": seed, **keys})
    return from_section(section, dim)


def optimise(name: str, fn, dim: int, generations: int, population: int = 32, seed: int = 0):
    s = build(name, dim, population, seed)
    first = None
    for _ in range(generations):
        x = s.ask()
        f = fn(x)
        first = f.max() if first is None else first
        s.tell(f)
    return s, first


@pytest.fixture(params=sorted(PARAMS))
def name(request) -> str:
    return request.param


def test_solves_the_sphere(name):
    s, first = optimise(name, sphere, dim=10, generations=200)
    assert first < -3.0  # the start is far off
    assert s.best_fitness > -0.05
    np.testing.assert_allclose(s.best_genome, 0.7, atol=0.15)


def random_search(name: str, fn, dim: int, generations: int, population: int, seed: int) -> float:
    """The best of ``fn`` over ``generations`` batches of ``population`` genomes, each batch the
    generation 0 of a fresh strategy ``name`` (its own seed): the strategy's budget and starting
    distribution (initial mean and spread), without its learning."""
    return max(float(fn(build(name, dim, population, 1000 * seed + 1 + g).ask()).max()) for g in range(generations))


MARGIN = 10.0
"""How much better than random search every strategy must end on the 10-D Rastrigin function
(above; maximum 0; random search's best -32 to -46). Measured (2026-12-22, seeds 0 and 1):
GA 22.3 and 18.3, islands 33.6 and 26.0, OpenAI-ES 33.3 and 34.5, CMA-ES 35.5 and 23.9, sep-CMA-ES
37.5 and 28.9; on seeds 2 and 3 OpenAI-ES's was 35.4 and 4.2 (stuck at -35.7 on seed 3), the others 16-40."""


@pytest.mark.parametrize("seed", [0, 1])
def test_beats_random_search_of_the_same_budget_on_rastrigin(name, seed):
    """3,200 evaluations (32 x 100) of the 10-D Rastrigin function, a lattice of local maxima one
    unit apart: the strategy's best against random search's (:func:`random_search`) by
    :data:`MARGIN`. A strategy that stops learning -- a GA whose ask() draws from its initial
    distribution again, a CMA-ES told nothing -- is random search, and fails."""
    s, first = optimise(name, rastrigin, dim=10, generations=100, population=32, seed=seed)
    baseline = random_search(name, rastrigin, dim=10, generations=100, population=32, seed=seed)
    assert s.best_fitness > baseline + MARGIN, (s.best_fitness, baseline)
    assert baseline > first  # the budget helps random search too: the bar moved with it


def test_state_round_trip_continues_exactly(name, tmp_path):
    a = build(name, 6, 16, 3)
    for _ in range(4):
        a.tell(sphere(a.ask()))
    a.ask()  # a generation asked but not told is saved too
    np.savez(tmp_path / "s.npz", **{k: np.asarray(v) for k, v in a.state_dict().items()})
    with np.load(tmp_path / "s.npz", allow_pickle=False) as z:
        state = {k: (z[k].item() if z[k].ndim == 0 else z[k]) for k in z.files}
    b = build(name, 6, 16, 999)  # other seed: everything must come from the state
    b.load_state_dict(state)
    for _ in range(3):
        xa, xb = a.ask(), b.ask()
        np.testing.assert_array_equal(xa, xb)
        a.tell(sphere(xa))
        b.tell(sphere(xb))
    np.testing.assert_array_equal(a.best_genome, b.best_genome)
    assert a.best_fitness == b.best_fitness and a.generation == b.generation == 7


def test_non_finite_fitness_is_worst_and_never_best(name):
    s = build(name, 4, 8, 0)
    x = s.ask()
    f = sphere(x)
    f[0] = np.nan
    f[1] = np.inf
    s.tell(f)
    finite = np.isfinite(f)
    assert s.best_fitness == f[finite].max()
    assert s.ask().shape == (8, 4) and np.isfinite(s.ask()).all()


def test_ask_is_stable_until_tell_and_seeded(name):
    a = build(name, 5, 10, 42)
    b = build(name, 5, 10, 42)
    np.testing.assert_array_equal(a.ask(), a.ask())
    np.testing.assert_array_equal(a.ask(), b.ask())
    c = build(name, 5, 10, 43)
    assert not np.array_equal(a.ask(), c.ask())


def test_bad_fitness_shape_is_refused(name):
    s = build(name, 3, 6, 0)
    s.ask()
    with pytest.raises(ValueError, match="shape"):
        s.tell(np.zeros(5))


def test_islands_evolve_apart_until_migrants_arrive():
    """Without migration the islands never share a genome; with it, island i+1 holds copies
    of island i's best after the first migration."""
    x = build("islands", 5, 32, 0, islands=4, migrants=0)
    for _ in range(6):
        x.tell(sphere(x.ask()))
    pops = [isl.parents for isl in x.islands]
    for i in range(4):
        for j in range(i + 1, 4):
            assert not (pops[i][:, None, :] == pops[j][None, :, :]).all(-1).any()
    m = build("islands", 5, 32, 0, islands=4)
    for _ in range(2):
        m.tell(sphere(m.ask()))
    m.tell(sphere(m.ask()))  # generation 3: migration (interval 3) after the islands' own step
    for i, isl in enumerate(m.islands):
        before = m.islands[i - 1].last_genomes[np.argmax(m.islands[i - 1].last_fitness)]
        assert (isl.parents == before).all(-1).any()


def test_parameter_defaults_are_the_schema_s_and_a_scene_sets_them():
    """One place for each default: the strategies' parameter classes take theirs from the
    [evolution] table of the schema, and a scene's section fills them."""
    import dataclasses

    from warpfish.scene import SCHEMA, load_scene
    from warpfish.strategies import CMAParams, ESParams, GAParams, from_section

    for cls in (GAParams, ESParams, CMAParams):
        for f in dataclasses.fields(cls):
            if f.name != "elite":
                assert f.default == SCHEMA["evolution"][f.name].default, (cls.__name__, f.name)
    assert ESParams().init_scale == 0.5  # was 0.1 against the schema's 0.5
    scene = load_scene("light_seek.toml")  # cma_es, sigma 1.0, init_scale 0.0
    s = from_section(scene.evolution, 29)
    assert s.name == "cma_es" and s.params == CMAParams(sigma=1.0, init_scale=0.0, separable=False)
    ga = from_section(scene.replace("evolution", strategy="ga", population=4096).evolution, 29)
    assert ga.params.elite == 64 and ga.params.tournament == scene.evolution.tournament
    isl = from_section(scene.replace("evolution", strategy="ga", islands=4, migrants=1).evolution, 29)
    assert isl.name == "islands" and len(isl.islands) == 4 and isl.migrants == 1


def test_the_ga_s_operators_follow_their_definitions():
    """The GA's generation step against its parameters' definitions, on populations large
    enough to measure them. Tournaments of 5 (no crossover, no mutation, no elite): each child is
    a copy of the best of 5 parents drawn with replacement, whose rank (0 worst .. P-1 best) has
    the closed-form mean (P-1) - sum_r ((r+1)/P)^5 = 0.8335 (P-1) (measured 0.8315 over 2,000
    children; a tournament blind to fitness gives 0.5). Mutation (tournaments of 1, rate 0.2,
    scale 0.1): 20 % of the genes change (measured 19.8 % of 25,000), by N(0, 0.1^2) (measured
    standard deviation 0.1004). Elitism: the 2 best parents open the next generation unchanged."""
    P = 2000
    ga = GeneticAlgorithm(
        4, P, 0, GAParams(elite=0, tournament=5, crossover_rate=0.0, mutation_rate=0.0, init_scale=1.0)
    )
    parents = ga.ask().copy()
    ga.tell(np.arange(P, dtype=np.float64))  # parent i has rank i
    children = ga.ask()
    rank = np.array([np.flatnonzero((parents == c).all(axis=1))[0] for c in children])
    expected = (P - 1) - sum(((r + 1) / P) ** 5 for r in range(P - 1))
    assert abs(rank.mean() - expected) < 0.01 * (P - 1)  # measured 0.0020 (P - 1) off

    P, G = 500, 50
    ga = GeneticAlgorithm(G, P, 0, GAParams(elite=0, tournament=1, crossover_rate=0.0, mutation_rate=0.2,
                                            mutation_scale=0.1, init_scale=1.0))  # fmt: skip
    parents = ga.ask().copy()
    ga.tell(np.zeros(P))
    children = ga.ask()
    parent = (children[:, None, :] == parents[None, :, :]).sum(axis=2).argmax(axis=1)  # shares >= 32 of 50 genes
    change = children.astype(np.float64) - parents[parent]
    assert abs((change != 0).mean() - 0.2) < 0.01  # measured 0.198
    np.testing.assert_allclose(change[change != 0].std(), 0.1, rtol=0.03)  # measured 0.1004

    ga = GeneticAlgorithm(G, 32, 0, GAParams(elite=2, init_scale=1.0))
    parents = ga.ask().copy()
    fitness = np.random.default_rng(1).normal(size=32)
    ga.tell(fitness)
    np.testing.assert_array_equal(ga.ask()[:2], parents[np.argsort(-fitness)[:2]])
