"""Population managers behind one interface: ``ask() -> genomes [P, G]``, ``tell(fitness [P])``.

Fitness is maximised. Every strategy keeps its whole state -- population, search
distribution, its numpy random generator -- in :meth:`Strategy.state_dict`, a mapping of plain
numpy arrays and JSON-able values, so a checkpoint restores it exactly (same future genomes).
Non-finite fitness is treated as the worst possible and never becomes the best.

- :class:`GeneticAlgorithm`: tournament selection, elitism, uniform or BLX-alpha crossover,
  Gaussian mutation (per-gene rate and scale).
- :class:`OpenAIES`: OpenAI-ES (Salimans et al. 2017): antithetic Gaussian perturbations,
  centred-rank fitness shaping, Adam on the mean.
- :class:`CMAES`: CMA-ES (Hansen 2016), or its separable variant sep-CMA-ES (Ros & Hansen
  2008, a diagonal covariance for large genomes), from the ``cmaes`` library; its whole state,
  the library's random generator included, is kept in plain arrays.
- :class:`IslandModel`: ``K`` GA sub-populations (islands) side by side, each with its own
  random stream; every ``interval`` generations each island sends copies of its ``migrants``
  best genomes to the next island of a ring, where they replace the worst (Whitley et al.
  1999; Cantu-Paz 2000). Island ``i`` is the contiguous block ``i`` of the population, so with
  as many workers as islands every island is evaluated on a device of its own.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from typing import Any

import numpy as np

from .scene import SCHEMA, EvolutionSection

__all__ = [
    "GAParams",
    "ESParams",
    "GeneticAlgorithm",
    "IslandModel",
    "OpenAIES",
    "Strategy",
    "CMAES",
    "CMAParams",
    "from_section",
]

_EVOLUTION = SCHEMA["evolution"]


def _key(name: str) -> Any:
    """A parameter that is the ``[evolution]`` key ``name``: its default is the schema's."""
    return dataclasses.field(default=_EVOLUTION[name].default)


class _Params:
    """Base of the strategies' parameter classes: every field but those in ``derived`` is the
    ``[evolution]`` key of its name, defaulting to the schema's default
    (:func:`_check_against_schema` holds them to it)."""

    derived: tuple[str, ...] = ()

    @classmethod
    def from_section(cls, evolution: EvolutionSection, **derived: Any):
        """The parameters the scene's ``[evolution]`` section sets, and ``derived``."""
        keys = {f.name: getattr(evolution, f.name) for f in dataclasses.fields(cls) if f.name not in cls.derived}
        return cls(**keys, **derived)


def _check_against_schema(cls: type) -> type:
    """``cls`` (a :class:`_Params` dataclass) if each of its fields not ``derived`` is an
    ``[evolution]`` key with the schema's default; else an ``AssertionError`` at import."""
    for f in dataclasses.fields(cls):
        if f.name in cls.derived:
            continue
        assert f.name in _EVOLUTION, f"{cls.__name__}.{f.name} is not an [evolution] key"
        assert f.default == _EVOLUTION[f.name].default, f"{cls.__name__}.{f.name}: default is not the schema's"
    return cls


def _worst_to_neg_inf(fitness: np.ndarray) -> np.ndarray:
    f = np.asarray(fitness, dtype=np.float64).copy()
    f[~np.isfinite(f)] = -np.inf
    return f


class Strategy:
    """Base class: subclasses implement ``_ask``/``_tell`` and declare their state fields."""

    name = "base"

    def __init__(self, genome_size: int, population: int, seed: int):
        if genome_size < 1 or population < 2:
            raise ValueError(f"need genome_size >= 1 and population >= 2, got {genome_size}, {population}")
        self.genome_size = int(genome_size)
        self.population = int(population)
        self.rng = np.random.default_rng(seed)
        self.generation = 0
        self.best_genome = np.zeros(self.genome_size, dtype=np.float32)
        self.best_fitness = -np.inf
        self.last_genomes = np.zeros((0, self.genome_size), dtype=np.float32)
        self.last_fitness = np.zeros(0)
        self._asked: np.ndarray | None = None

    # -- interface ---------------------------------------------------------------------------
    def ask(self) -> np.ndarray:
        """Genomes [P, G] (float32) of the current generation (the same array until ``tell``)."""
        if self._asked is None:
            self._asked = np.ascontiguousarray(self._ask(), dtype=np.float32)
        return self._asked

    def tell(self, fitness: np.ndarray) -> None:
        """Fitness [P] of the genomes returned by ``ask``; advances one generation."""
        genomes = self.ask()
        f = _worst_to_neg_inf(fitness)
        if f.shape != (self.population,):
            raise ValueError(f"fitness must have shape ({self.population},), got {f.shape}")
        i = int(np.argmax(f))
        if f[i] > self.best_fitness:
            self.best_fitness = float(f[i])
            self.best_genome = genomes[i].copy()
        self._tell(genomes, f)
        self.last_genomes, self.last_fitness = genomes.copy(), f
        self._asked = None
        self.generation += 1

    def candidates(self, k: int) -> np.ndarray:
        """Champion candidates [n, G]: the best genome ever, the ``k`` best of the last
        generation (and, for a distribution-based strategy, its mean), duplicates removed."""
        order = np.argsort(-self.last_fitness, kind="stable")[:k]
        c = np.concatenate([self.best_genome[None], self.last_genomes[order], self._extra_candidates()])
        _, first = np.unique(c, axis=0, return_index=True)
        return c[np.sort(first)]

    def _extra_candidates(self) -> np.ndarray:
        return np.zeros((0, self.genome_size), dtype=np.float32)

    # -- state -------------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue exactly: arrays and JSON-able values only."""
        d = {
            "strategy": self.name,
            "genome_size": self.genome_size,
            "population": self.population,
            "generation": self.generation,
            "rng": json.dumps(self.rng.bit_generator.state),
            "best_genome": self.best_genome,
            "best_fitness": self.best_fitness,
            "asked": self._asked if self._asked is not None else np.zeros((0, self.genome_size), np.float32),
            "last_genomes": self.last_genomes,
            "last_fitness": self.last_fitness,
        }
        d.update(self._state())
        return d

    def load_state_dict(self, d: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` output (raises ``ValueError`` on a mismatch)."""
        if d["strategy"] != self.name:
            raise ValueError(f"state is of strategy {d['strategy']!r}, not {self.name!r}")
        if int(d["genome_size"]) != self.genome_size or int(d["population"]) != self.population:
            raise ValueError(
                f"state is for genome size {d['genome_size']} and population {d['population']}, "
                f"not {self.genome_size} and {self.population}"
            )
        self.generation = int(d["generation"])
        self.rng.bit_generator.state = json.loads(str(d["rng"]))
        self.best_genome = np.asarray(d["best_genome"], dtype=np.float32).copy()
        self.best_fitness = float(d["best_fitness"])
        asked = np.asarray(d["asked"], dtype=np.float32)
        self._asked = asked.copy() if asked.size else None
        self.last_genomes = np.asarray(d["last_genomes"], dtype=np.float32).reshape(-1, self.genome_size).copy()
        self.last_fitness = np.asarray(d["last_fitness"], dtype=np.float64).copy()
        self._load(d)

    def _state(self) -> dict[str, Any]:
        return {}

    def _load(self, d: dict[str, Any]) -> None:
        pass

    def _ask(self) -> np.ndarray:
        raise NotImplementedError

    def _tell(self, genomes: np.ndarray, fitness: np.ndarray) -> None:
        raise NotImplementedError


@_check_against_schema
@dataclass(frozen=True)
class GAParams(_Params):
    """``elite`` genomes copied unchanged; parents by ``tournament``-size tournaments;
    ``crossover`` "uniform" or "blx" (BLX-alpha with ``blx_alpha``) applied with probability
    ``crossover_rate``; each gene mutated with probability ``mutation_rate`` by
    N(0, ``mutation_scale``^2); generation 0 is N(0, ``init_scale``^2). All but ``elite`` are
    ``[evolution]`` keys (defaults: the schema's); a scene's ``elite`` comes from its
    ``elite_fraction`` (:func:`from_section`)."""

    derived = ("elite",)

    elite: int = 2
    tournament: int = _key("tournament")
    crossover: str = _key("crossover")
    crossover_rate: float = _key("crossover_rate")
    blx_alpha: float = _key("blx_alpha")
    mutation_rate: float = _key("mutation_rate")
    mutation_scale: float = _key("mutation_scale")
    init_scale: float = _key("init_scale")


class GeneticAlgorithm(Strategy):
    name = "ga"

    def __init__(self, genome_size: int, population: int, seed: int, params: GAParams = GAParams()):
        super().__init__(genome_size, population, seed)
        if params.crossover not in ("uniform", "blx"):
            raise ValueError(f"crossover must be 'uniform' or 'blx', got {params.crossover!r}")
        if not 0 <= params.elite < population:
            raise ValueError(f"elite must be in [0, population), got {params.elite}")
        if params.tournament < 1:
            raise ValueError(f"tournament must be >= 1, got {params.tournament}")
        self.params = params
        self.parents = np.zeros((0, genome_size), dtype=np.float32)
        self.parent_fitness = np.zeros(0)

    def _state(self) -> dict[str, Any]:
        return {"parents": self.parents, "parent_fitness": self.parent_fitness}

    def _load(self, d: dict[str, Any]) -> None:
        self.parents = np.asarray(d["parents"], dtype=np.float32).copy()
        self.parent_fitness = np.asarray(d["parent_fitness"], dtype=np.float64).copy()

    def _ask(self) -> np.ndarray:
        p, rng, P, G = self.params, self.rng, self.population, self.genome_size
        if len(self.parents) == 0:
            return rng.normal(0.0, p.init_scale, (P, G))
        f = self.parent_fitness
        order = np.argsort(-f, kind="stable")
        children = [self.parents[order[: p.elite]].astype(np.float64)]
        n = P - p.elite

        def select(k: int) -> np.ndarray:
            cand = rng.integers(0, len(f), size=(k, p.tournament))
            return cand[np.arange(k), np.argmax(f[cand], axis=1)]

        a = self.parents[select(n)].astype(np.float64)
        b = self.parents[select(n)].astype(np.float64)
        cross = rng.random(n) < p.crossover_rate
        if p.crossover == "uniform":
            mask = rng.random((n, G)) < 0.5
            kids = np.where(mask, a, b)
        else:
            lo, hi = np.minimum(a, b), np.maximum(a, b)
            span = hi - lo
            kids = rng.uniform(lo - p.blx_alpha * span, hi + p.blx_alpha * span)
        kids = np.where(cross[:, None], kids, a)
        mutate = rng.random((n, G)) < p.mutation_rate
        kids = kids + mutate * rng.normal(0.0, p.mutation_scale, (n, G))
        children.append(kids)
        return np.concatenate(children, axis=0)

    def _tell(self, genomes: np.ndarray, fitness: np.ndarray) -> None:
        self.parents = genomes.copy()
        self.parent_fitness = fitness.copy()


@_check_against_schema
@dataclass(frozen=True)
class ESParams(_Params):
    """OpenAI-ES: perturbation scale ``sigma``, Adam ``learning_rate`` (beta 0.9 / 0.999),
    L2 ``weight_decay`` on the mean, initial mean N(0, ``init_scale``^2); ``[evolution]`` keys
    (defaults: the schema's)."""

    sigma: float = _key("sigma")
    learning_rate: float = _key("learning_rate")
    weight_decay: float = _key("weight_decay")
    init_scale: float = _key("init_scale")


def centered_ranks(f: np.ndarray) -> np.ndarray:
    """Ranks mapped to [-0.5, 0.5]; -inf ranks lowest."""
    ranks = np.empty(len(f))
    ranks[np.argsort(f, kind="stable")] = np.arange(len(f))
    return ranks / max(1, len(f) - 1) - 0.5


class OpenAIES(Strategy):
    name = "openai_es"

    def __init__(self, genome_size: int, population: int, seed: int, params: ESParams = ESParams()):
        if population % 2:
            raise ValueError(f"OpenAI-ES samples antithetic pairs: population must be even, got {population}")
        super().__init__(genome_size, population, seed)
        self.params = params
        self.mean = self.rng.normal(0.0, params.init_scale, genome_size)
        self.m = np.zeros(genome_size)
        self.v = np.zeros(genome_size)
        self.noise = np.zeros((0, genome_size))

    def _state(self) -> dict[str, Any]:
        return {"mean": self.mean, "adam_m": self.m, "adam_v": self.v, "noise": self.noise}

    def _extra_candidates(self) -> np.ndarray:
        return self.mean[None].astype(np.float32)

    def _load(self, d: dict[str, Any]) -> None:
        self.mean = np.asarray(d["mean"], dtype=np.float64).copy()
        self.m = np.asarray(d["adam_m"], dtype=np.float64).copy()
        self.v = np.asarray(d["adam_v"], dtype=np.float64).copy()
        self.noise = np.asarray(d["noise"], dtype=np.float64).copy()

    def _ask(self) -> np.ndarray:
        half = self.rng.normal(0.0, 1.0, (self.population // 2, self.genome_size))
        self.noise = np.concatenate([half, -half])
        return self.mean + self.params.sigma * self.noise

    def _tell(self, genomes: np.ndarray, fitness: np.ndarray) -> None:
        p = self.params
        w = centered_ranks(fitness)
        grad = w @ self.noise / (len(w) * p.sigma) - p.weight_decay * self.mean
        t = self.generation + 1
        self.m = 0.9 * self.m + 0.1 * grad
        self.v = 0.999 * self.v + 0.001 * grad * grad
        mhat = self.m / (1 - 0.9**t)
        vhat = self.v / (1 - 0.999**t)
        self.mean = self.mean + p.learning_rate * mhat / (np.sqrt(vhat) + 1e-8)


@_check_against_schema
@dataclass(frozen=True)
class CMAParams(_Params):
    """CMA-ES: initial step size ``sigma`` (the search distribution's standard deviation per
    gene), initial mean N(0, ``init_scale``^2), ``separable`` for sep-CMA-ES (diagonal
    covariance: O(G) per sample instead of O(G^2), for genomes of thousands of genes);
    ``[evolution]`` keys (defaults: the schema's)."""

    sigma: float = _key("sigma")
    init_scale: float = _key("init_scale")
    separable: bool = _key("separable")


class CMAES(Strategy):
    """CMA-ES through the ``cmaes`` library (a dependency of warpfish).

    The library minimises, so it is told ``-fitness``; a non-finite fitness (an unstable
    genome) is told as ``+inf`` and ranks last. The optimiser's attributes (mean, step size,
    covariance, evolution paths, its ``RandomState``) are written to :meth:`state_dict` as
    arrays and one JSON string, so a resumed run asks for exactly the same genomes.
    """

    name = "cma_es"

    def __init__(self, genome_size: int, population: int, seed: int, params: CMAParams = CMAParams()):
        super().__init__(genome_size, population, seed)
        import cmaes

        if not params.sigma > 0:
            raise ValueError(f"sigma must be > 0, got {params.sigma}")
        self.params = params
        mean = self.rng.normal(0.0, params.init_scale, genome_size)
        cls = cmaes.SepCMA if params.separable else cmaes.CMA
        lib_seed = int(self.rng.integers(0, 2**31 - 1))
        self.opt = cls(mean=mean, sigma=params.sigma, seed=lib_seed, population_size=population)
        self.opt._funhist_values[:] = 0.0  # np.empty in the library: make the state deterministic
        self.samples = np.zeros((0, genome_size))

    def _ask(self) -> np.ndarray:
        self.samples = np.stack([self.opt.ask() for _ in range(self.population)])
        return self.samples

    def _tell(self, genomes: np.ndarray, fitness: np.ndarray) -> None:
        values = np.where(np.isfinite(fitness), -fitness, np.inf)
        self.opt.tell([(x, float(v)) for x, v in zip(self.samples, values, strict=True)])

    def _extra_candidates(self) -> np.ndarray:
        return self.opt.mean[None].astype(np.float32)

    def _state(self) -> dict[str, Any]:
        arrays, scalars = {}, {}
        for k, v in self.opt.__dict__.items():
            if k == "_rng":
                name, keys, pos, has_gauss, cached = v.get_state()
                scalars[k] = [name, keys.tolist(), int(pos), int(has_gauss), float(cached)]
            elif isinstance(v, np.ndarray) and v.ndim > 0:
                arrays[f"cma{k}"] = v
            else:
                scalars[k] = v.item() if isinstance(v, np.generic | np.ndarray) else v
        return {"samples": self.samples, "cma_scalars": json.dumps(scalars), **arrays}

    def _load(self, d: dict[str, Any]) -> None:
        self.samples = np.asarray(d["samples"], dtype=np.float64).reshape(-1, self.genome_size).copy()
        scalars = json.loads(str(d["cma_scalars"]))
        name, keys, pos, has_gauss, cached = scalars.pop("_rng")
        self.opt._rng.set_state((name, np.asarray(keys, dtype=np.uint32), pos, has_gauss, cached))
        for k, v in scalars.items():
            setattr(self.opt, k, v)
        for k, v in d.items():
            if k.startswith("cma_") and k != "cma_scalars":
                setattr(self.opt, k[3:], np.asarray(v, dtype=np.float64).copy())


class IslandModel(Strategy):
    """``islands`` GAs of ``population / islands`` genomes each (seeds ``[seed, island]``),
    with ring migration of ``migrants`` genomes every ``interval`` generations."""

    name = "islands"

    def __init__(
        self, genome_size: int, population: int, seed: int, islands: int, interval: int, migrants: int, params: GAParams
    ):
        if islands < 2 or population % islands:
            raise ValueError(f"need islands >= 2 dividing the population, got {islands} for {population}")
        n = population // islands
        if not 0 <= migrants < n or interval < 1:
            raise ValueError(f"need 0 <= migrants < {n} (island size) and interval >= 1")
        super().__init__(genome_size, population, seed)
        elite = min(params.elite, n - 1)
        sub = GAParams(**{**params.__dict__, "elite": elite})
        seeds = [int(np.random.SeedSequence([seed, i]).generate_state(1)[0]) for i in range(islands)]
        self.islands = [GeneticAlgorithm(genome_size, n, s, sub) for s in seeds]
        self.size, self.interval, self.migrants = n, int(interval), int(migrants)

    def _ask(self) -> np.ndarray:
        return np.concatenate([isl.ask() for isl in self.islands])

    def _tell(self, genomes: np.ndarray, fitness: np.ndarray) -> None:
        for i, isl in enumerate(self.islands):
            isl.tell(fitness[i * self.size : (i + 1) * self.size])
        if self.migrants and (self.generation + 1) % self.interval == 0:
            self.migrate()

    def migrate(self) -> None:
        """Ring migration: island i's best ``migrants`` replace island i+1's worst (copies)."""
        best = []
        for isl in self.islands:
            order = np.argsort(-isl.parent_fitness, kind="stable")[: self.migrants]
            best.append((isl.parents[order].copy(), isl.parent_fitness[order].copy()))
        for i, isl in enumerate(self.islands):
            genomes, fit = best[i - 1]
            worst = np.argsort(isl.parent_fitness, kind="stable")[: self.migrants]
            isl.parents[worst] = genomes
            isl.parent_fitness[worst] = fit

    def _state(self) -> dict[str, Any]:
        d: dict[str, Any] = {}
        for i, isl in enumerate(self.islands):
            d.update({f"island{i}.{k}": v for k, v in isl.state_dict().items()})
        return d

    def _load(self, d: dict[str, Any]) -> None:
        for i, isl in enumerate(self.islands):
            prefix = f"island{i}."
            sub = {k[len(prefix) :]: v for k, v in d.items() if k.startswith(prefix)}
            if not sub:
                raise ValueError(f"state has no island {i}")
            isl.load_state_dict(sub)


def from_section(evolution: EvolutionSection, genome_size: int) -> Strategy:
    """The strategy of a scene's ``[evolution]`` section (its combinations -- an even
    population for openai_es, islands of GAs that divide the population -- were checked when
    the section was made). A GA's elitism is in proportion to the population: 2 of 48 on a
    CPU, 64 of 4096 on a GPU."""
    e = evolution
    cls = {"ga": GAParams, "openai_es": ESParams, "cma_es": CMAParams}[e.strategy]
    derived = {}
    if e.strategy == "ga":
        n = e.population // e.islands
        derived["elite"] = min(n - 1, max(2, round(e.elite_fraction * n)))
    params = cls.from_section(e, **derived)
    if e.islands > 1:
        return IslandModel(genome_size, e.population, e.seed, e.islands, e.migration_interval, e.migrants, params)
    return {"ga": GeneticAlgorithm, "openai_es": OpenAIES, "cma_es": CMAES}[e.strategy](
        genome_size, e.population, e.seed, params
    )
