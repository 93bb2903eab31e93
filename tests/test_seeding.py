"""The vectorised SeedSequence hash against NumPy's own, word for word."""

from __future__ import annotations

import numpy as np
import pytest

from warpfish.evaluate import fish_seeds
from warpfish.seeding import seed_sequence_words


@pytest.mark.parametrize(
    "prefix",
    [[], [0], [0, 0], [7, 3], [2**32 - 1, 12], [2**32, 5], [2**40 + 17, 2**33, 9], [123456789012345678901234567890]],
)
@pytest.mark.parametrize("n_words", [1, 3, 9])
def test_words_match_numpy_seed_sequence(prefix, n_words):
    """Every prefix length (the pool of 4 filled, short or overflowing), prefix values of one
    word and of several, and more output words than the pool holds."""
    rng = np.random.default_rng(1)
    a = np.concatenate([[0, 1, 2**32 - 1], rng.integers(0, 2**32, 40)])
    b = np.concatenate([[0, 2**31, 5], rng.integers(0, 2**32, 40)])
    got = seed_sequence_words(prefix, a, b, n_words=n_words)
    ss = np.random.SeedSequence
    want = np.stack([ss([*prefix, int(x), int(y)]).generate_state(n_words) for x, y in zip(a, b, strict=True)])
    np.testing.assert_array_equal(got, want)
    one = seed_sequence_words(prefix, a, n_words=n_words)  # a single column: entropy one word shorter
    want1 = np.stack([ss([*prefix, int(x)]).generate_state(n_words) for x in a])
    np.testing.assert_array_equal(one, want1)


def test_fish_seeds_are_the_per_fish_seed_sequences():
    """The evolution's noise seeds, genome-major with the trials inner, as built one fish at a time."""
    genomes = np.array([0, 3, 4, 1023])
    got = fish_seeds(2026, 17, genomes, 3)
    ss = np.random.SeedSequence
    want = [ss([2026, 17, int(g), k]).generate_state(1)[0] & 0x7FFFFFFF for g in genomes for k in range(3)]
    np.testing.assert_array_equal(got, np.asarray(want, dtype=np.int64))
    assert got.dtype == np.int64 and (got >= 0).all() and (got < 2**31).all()


def test_bad_entropy_is_refused():
    with pytest.raises(ValueError, match="non-negative"):
        seed_sequence_words([-1], np.arange(3))
    with pytest.raises(ValueError, match="2\\*\\*32"):
        seed_sequence_words([1], np.array([2**32]))
    with pytest.raises(ValueError, match="one length"):
        seed_sequence_words([1], np.arange(3), np.arange(4))


def test_no_entropy_at_all_is_numpys_empty_sequence():
    np.testing.assert_array_equal(seed_sequence_words([], n_words=6)[0], np.random.SeedSequence([]).generate_state(6))
