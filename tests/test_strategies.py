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


def test_state_between_generations_round_trips(name):
    """What a checkpoint holds: the state right after a tell (nothing asked yet), and that of a
    strategy never asked; a strategy loaded from either asks for the same genomes."""
    for told in (2, 0):
        a = build(name, 6, 16, 3)
        for _ in range(told):
            a.tell(sphere(a.ask()))
        b = build(name, 6, 16, 999)
        b.load_state_dict({k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in a.state_dict().items()})
        for _ in range(2):
            xa, xb = a.ask(), b.ask()
            np.testing.assert_array_equal(xa, xb)
            a.tell(sphere(xa))
            b.tell(sphere(xb))


def test_a_state_of_another_shape_or_strategy_is_refused(name):
    """load_state_dict refuses (ValueError) a state of another strategy, or of another genome
    size or population even where the other matches."""
    state = build(name, 6, 16, 3).state_dict()
    other = "ga" if name != "ga" else "openai_es"
    for s in (build(name, 7, 16, 3), build(name, 6, 32, 3), build(other, 6, 16, 3)):
        with pytest.raises(ValueError, match="state is"):
            s.load_state_dict(state)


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
    assert GAParams().elite == 2  # a GA made without a scene: the floor a scene's gets ("at least 2 genomes")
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


def search_centre(s) -> np.ndarray:
    """What generation 0 is drawn around and spread by init_scale: a GA's (an island model's)
    genomes themselves, an ES's or a CMA-ES's mean (a vector of G genes)."""
    if s.name in ("ga", "islands"):
        return s.ask().astype(np.float64).ravel()
    return np.asarray(s.mean if s.name == "openai_es" else s.opt.mean, dtype=np.float64)


def test_generation_0_is_normal_around_zero_with_the_init_scale(name):
    """init_scale is "the standard deviation of the initial genomes (ES: of the mean)" around 0
    (the schema): 20,000 GA genes, or an ES's / a CMA-ES's mean of 4,000 genes, drawn with
    init_scale 0.3 have mean 0 (within 4 standard errors) and standard deviation 0.3 (within 4 %,
    4 standard errors of 4,000 draws)."""
    big = name in ("ga", "islands")
    s = build(name, 50 if big else 4000, 400 if big else 4, 7, init_scale=0.3)
    x = search_centre(s)
    assert abs(x.mean()) < 4 * 0.3 / np.sqrt(len(x)), x.mean()
    np.testing.assert_allclose(x.std(), 0.3, rtol=0.04)


def ga_children(params: GAParams, parents: np.ndarray, seed: int = 0) -> np.ndarray:
    """The children [P, G] a GA of ``params`` asks for after ``parents`` [P, G], all told the
    same fitness (so that any tournament picks uniformly)."""
    ga = GeneticAlgorithm(parents.shape[1], len(parents), seed, params)
    ga.ask()
    ga.tell(np.zeros(len(parents)))
    ga.parents = parents.astype(np.float32)
    return ga.ask().astype(np.float64)


def test_uniform_crossover_takes_each_gene_from_either_parent():
    """Uniform crossover with rate 0.3, no mutation, no elite, tournaments of 1: 30 % of the
    children take each gene from one of two parents, at even odds, the others are copies of
    one parent. Every parent's genes are distinct numbers, so each child gene names its parent.
    1,000 children of 40 genes: the share of children with two parents is 0.3 (binomial standard
    error 0.015; two parents the same, 1 in 1,000), and a crossed child's gene comes from the
    parent of its gene 0 half the time (standard error 0.005 over ~11,700 genes)."""
    P, G = 1000, 40
    parents = np.random.default_rng(3).normal(size=(P, G))
    params = GAParams(elite=0, tournament=1, crossover="uniform", crossover_rate=0.3, mutation_rate=0.0)
    kids = ga_children(params, parents)
    source = np.argmax(kids[:, None, :] == parents.astype(np.float32)[None, :, :].astype(np.float64), axis=1)
    assert (kids == parents.astype(np.float32)[source, np.arange(G)]).all()  # every gene is a parent's
    crossed = np.array([len(set(s)) == 2 for s in source])
    assert all(len(set(s)) <= 2 for s in source)
    assert abs(crossed.mean() - 0.3) < 0.05, crossed.mean()
    same = source[crossed][:, 1:] == source[crossed][:, :1]
    assert abs(same.mean() - 0.5) < 0.02, same.mean()


def test_blx_crossover_draws_each_gene_from_the_parents_interval_widened_by_alpha():
    """BLX-alpha (alpha 0.5, rate 1, no mutation, no elite, tournaments of 1) of parents whose
    genes are all 0 or all 1: a child of a 0-parent and a 1-parent draws each gene uniformly from
    [-alpha, 1 + alpha] = [-0.5, 1.5] (mean 0.5, standard deviation 2 / sqrt(12) = 0.577), one of
    two equal parents is that parent. 400 children of 50 genes, half of them blends: their ~10,000
    genes' mean within 0.02 (3.5 standard errors), standard deviation within 3 %, the extremes
    within 0.01 of the interval's ends."""
    P, G = 400, 50
    parents = np.repeat((np.arange(P) % 2)[:, None], G, axis=1).astype(np.float64)
    params = GAParams(elite=0, tournament=1, crossover="blx", crossover_rate=1.0, blx_alpha=0.5, mutation_rate=0.0)
    kids = ga_children(params, parents)
    copies = (kids == 0).all(axis=1) | (kids == 1).all(axis=1)
    assert 0.4 < copies.mean() < 0.6  # a and b equal: half the time
    blend = kids[~copies].ravel()
    assert blend.min() >= -0.5 and blend.max() <= 1.5
    assert blend.min() < -0.49 and blend.max() > 1.49
    assert abs(blend.mean() - 0.5) < 0.02, blend.mean()
    np.testing.assert_allclose(blend.std(), 2 / np.sqrt(12), rtol=0.03)


def test_centered_ranks_spread_evenly_over_minus_to_plus_one_half():
    """OpenAI-ES's fitness shaping: the worst genome -0.5, the best +0.5, even steps between,
    summing to 0; a non-finite fitness (told as -inf) ranks lowest."""
    from warpfish.strategies import centered_ranks

    f = np.array([3.0, -np.inf, 1.0, 2.0, 5.0])
    np.testing.assert_allclose(centered_ranks(f), [0.25, -0.5, -0.25, 0.0, 0.5], atol=1e-15)
    np.testing.assert_allclose(centered_ranks(np.array([2.0, 1.0])), [0.5, -0.5])


def test_openai_es_step_is_adam_on_the_es_gradient_estimate():
    """OpenAI-ES (Salimans et al. 2017) with weight decay: generation t samples the mean plus
    sigma times antithetic standard normal noise eps; its gradient estimate is
    g = sum_i w_i eps_i / (P sigma) - weight_decay * mean, w the centred ranks of the fitness,
    and the mean takes an Adam step (beta 0.9 / 0.999, epsilon 1e-8, bias-corrected). Four
    generations on the sphere against that closed form, computed here from the noise alone
    (float64 round-off). The first step moves every gene by exactly the learning rate."""
    P, G, sigma, lr, wd = 8, 5, 0.1, 0.05, 0.05
    s = build("openai_es", G, P, 4, sigma=sigma, learning_rate=lr, weight_decay=wd)
    mean, m, v = s.mean.copy(), np.zeros(G), np.zeros(G)
    for t in range(1, 5):
        x = s.ask()
        eps = s.noise
        np.testing.assert_array_equal(eps[P // 2 :], -eps[: P // 2])  # antithetic pairs
        np.testing.assert_allclose(x, mean + sigma * eps, rtol=1e-6, atol=1e-6)  # float32 genomes
        f = sphere(x)
        w = np.argsort(np.argsort(f)) / (P - 1) - 0.5
        g = w @ eps / (P * sigma) - wd * mean
        m, v = 0.9 * m + 0.1 * g, 0.999 * v + 0.001 * g * g
        step = lr * (m / (1 - 0.9**t)) / (np.sqrt(v / (1 - 0.999**t)) + 1e-8)
        if t == 1:
            np.testing.assert_allclose(np.abs(step), lr, rtol=1e-6)
        mean = mean + step
        s.tell(f)
        np.testing.assert_allclose(s.mean, mean, rtol=1e-12, atol=1e-14)


def test_constructors_refuse_what_they_cannot_run():
    """Each strategy's constructor refuses the arguments it cannot run (ValueError), the
    island model's included: its islands must divide the population, migrants fit in an island,
    migrate at least every generation."""
    from warpfish.strategies import CMAES, CMAParams, IslandModel, OpenAIES

    bad = [
        lambda: GeneticAlgorithm(0, 8, 0),
        lambda: GeneticAlgorithm(3, 1, 0, GAParams(elite=0)),
        lambda: GeneticAlgorithm(3, 8, 0, GAParams(crossover="one-point")),
        lambda: GeneticAlgorithm(3, 8, 0, GAParams(elite=8)),
        lambda: GeneticAlgorithm(3, 8, 0, GAParams(elite=-1)),
        lambda: GeneticAlgorithm(3, 8, 0, GAParams(tournament=0)),
        lambda: OpenAIES(3, 7, 0),
        lambda: CMAES(3, 8, 0, CMAParams(sigma=0.0)),
        lambda: IslandModel(3, 8, 0, 1, 1, 1, GAParams()),
        lambda: IslandModel(3, 32, 0, 3, 1, 1, GAParams()),
        lambda: IslandModel(3, 32, 0, 4, 1, 8, GAParams()),
        lambda: IslandModel(3, 32, 0, 4, 1, -1, GAParams()),
        lambda: IslandModel(3, 32, 0, 4, 0, 1, GAParams()),
    ]
    for i, make in enumerate(bad):
        with pytest.raises(ValueError):
            make()
            pytest.fail(f"case {i} accepted")
    GeneticAlgorithm(1, 2, 0, GAParams(elite=1, tournament=1))  # the smallest of each is accepted
    OpenAIES(1, 2, 0)
    IslandModel(1, 4, 0, 2, 1, 1, GAParams(elite=0))


def test_elitism_follows_the_population_and_fits_each_island():
    """A scene's GA keeps elite_fraction of its population (of each island's) unchanged, at least
    2 genomes, at most all but one: 2 of 48 (the CPU default: 0.75, rounded, raised to the floor
    of 2), 64 of 4,096, 1 of 2, 16 of each of 4 islands of 1,024, 1 of islands of 2. An island model given a
    GA's parameters whose elite does not fit an island keeps all but one of each island."""
    from warpfish.strategies import IslandModel

    def elite(population, islands=1):
        s = build("islands" if islands > 1 else "ga", 3, population, 0, islands=islands, migrants=1)
        return {isl.params.elite for isl in s.islands} if islands > 1 else s.params.elite

    assert elite(48) == 2 and elite(4096) == 64 and elite(2) == 1
    assert elite(4096, 4) == {16} and elite(8, 4) == {1} and elite(48, 2) == {2}  # islands = 2: two islands
    s = IslandModel(3, 8, 0, 4, 1, 1, GAParams(elite=2))
    assert [isl.params.elite for isl in s.islands] == [1] * 4
    for _ in range(3):
        s.tell(sphere(s.ask()))
    assert s.ask().shape == (8, 3)


def test_tournaments_can_pick_every_parent():
    """Tournaments of 1 among equal fitness pick uniformly among all P parents, the first
    (the previous generation's best, an elite) included: 100 generations of 4 children of 4
    parents, each parent picked 100 times (binomial standard deviation 8.7; within 40)."""
    P = 4
    parents = np.arange(P, dtype=np.float64)[:, None] * np.ones((1, 3))
    params = GAParams(elite=0, tournament=1, crossover_rate=0.0, mutation_rate=0.0)
    picked = np.concatenate([ga_children(params, parents, seed)[:, 0] for seed in range(100)])
    counts = np.bincount(picked.astype(int), minlength=P)
    assert (np.abs(counts - 100) < 40).all(), counts


def test_champion_candidates_are_the_best_ever_the_last_best_and_the_mean(name):
    """candidates(k), what the champion is chosen among at a run's end: the best genome ever
    (first), the k best of the last generation and, for OpenAI-ES and CMA-ES, the search mean;
    no genome twice. Before any generation: only the (zero) best genome and the mean."""
    s = build(name, 4, 8, 0)
    assert s.last_genomes.shape == (0, 4) and s.last_fitness.shape == (0,)  # no last generation yet
    fresh = s.candidates(3)
    np.testing.assert_array_equal(fresh[0], np.zeros(4))
    assert len(fresh) == (1 if name in ("ga", "islands") else 2)
    for _ in range(3):
        s.tell(sphere(s.ask()))
    c = s.candidates(3)
    top = s.last_genomes[np.argsort(-s.last_fitness)[:3]]
    means = [] if name in ("ga", "islands") else [s.mean if name == "openai_es" else s.opt.mean]
    expected = {tuple(g) for g in [s.best_genome, *top, *np.asarray(means, dtype=np.float32)]}
    np.testing.assert_array_equal(c[0], s.best_genome)
    assert {tuple(g) for g in c} == expected and len(c) == len(expected)


def test_parameters_are_frozen(name):
    """A strategy's parameters are the scene's, left out of its state_dict: a checkpoint
    resumes exactly only if they cannot change under a running strategy (and they hash)."""
    import dataclasses

    s = build(name, 3, 8, 0)
    params = s.islands[0].params if name == "islands" else s.params
    field = dataclasses.fields(params)[0].name
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(params, field, getattr(params, field))
    hash(params)


def test_separable_selects_sep_cma_es():
    """separable = true is sep-CMA-ES (Ros & Hansen 2008; cmaes.SepCMA: a diagonal covariance,
    G numbers), false the full CMA-ES (cmaes.CMA: a G x G covariance)."""
    import cmaes

    full, sep = build("cma_es", 6, 8, 0), build("sep_cma_es", 6, 8, 0)
    assert isinstance(full.opt, cmaes.CMA) and not isinstance(full.opt, cmaes.SepCMA)
    assert isinstance(sep.opt, cmaes.SepCMA)
    assert full.state_dict()["cma_C"].shape == (6, 6) and sep.state_dict()["cma_C"].shape == (6,)


def test_openai_es_samples_the_mean_plus_sigma_times_antithetic_standard_normal_noise():
    """OpenAI-ES's generation: the mean plus sigma N(0, 1) perturbations, the second half of the
    population the first's mirror images. 200 pairs of 50 genes, sigma 0.2: the perturbations'
    mean 0 (within 4 standard errors) and standard deviation 0.2 (within 3 %, 4 standard errors)."""
    s = build("openai_es", 50, 400, 5, sigma=0.2)
    d = s.ask().astype(np.float64) - s.mean
    np.testing.assert_allclose(d[200:], -d[:200], atol=1e-6)
    assert abs(d[:200].mean()) < 4 * 0.2 / np.sqrt(d[:200].size), d[:200].mean()
    np.testing.assert_allclose(d[:200].std(), 0.2, rtol=0.03)


def test_islands_migrate_every_interval_generations_only():
    """Migration (interval 3, 1 migrant) changes an island's parents -- its last generation --
    after generations 3 and 6 only: after the others each island breeds from its own genomes."""
    m = build("islands", 5, 32, 0, islands=4, migrants=1, migration_interval=3)
    for g in range(1, 8):
        m.tell(sphere(m.ask()))
        own = [(isl.parents == isl.last_genomes).all() for isl in m.islands]
        assert own == [g % 3 != 0] * 4, (g, own)


def test_a_generation_of_only_non_finite_fitness_never_becomes_the_best(name):
    """Non-finite fitness "never becomes the best": a generation of only unstable genomes
    leaves the best genome (zeros) and fitness (-inf) as they were, and the next finite one
    sets them."""
    s = build(name, 4, 8, 0)
    s.tell(np.full(8, np.nan))
    assert s.best_fitness == -np.inf
    np.testing.assert_array_equal(s.best_genome, np.zeros(4))
    x = s.ask()
    f = sphere(x)
    s.tell(f)
    assert s.best_fitness == f.max()
    np.testing.assert_array_equal(s.best_genome, x[np.argmax(f)])
