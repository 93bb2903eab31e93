"""NumPy's ``SeedSequence`` hash, vectorised over the last entries of many entropy lists.

An evolution gives every fish of a generation its own noise seed,
``SeedSequence([seed, generation, genome, trial]).generate_state(1)[0]``. Built one
``SeedSequence`` at a time that costs ~30 us a fish: ~0.5 s a generation for 16,384 fish, a
third of a GPU generation. :func:`seed_sequence_words` computes the same words for a whole
batch at once with NumPy's algorithm (``numpy/random/bit_generator.pyx``: the entropy mixed
into a pool of 4 uint32 words by ``hashmix`` / ``mix``, the output words hashed from the pool),
bit for bit (``tests/test_seeding.py`` checks it against ``np.random.SeedSequence``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["seed_sequence_words"]

_POOL = 4
_INIT_A, _MULT_A = 0x43B0D7E5, 0x931E8875
_INIT_B, _MULT_B = 0x8B51F9DD, 0x58F38DED
_MIX_L, _MIX_R = 0xCA01F9DD, 0x4973F715
_SHIFT = 16
_MASK = 0xFFFFFFFF


def _words(n: int) -> list[int]:
    """A non-negative integer as little-endian uint32 words (0 as one word), as NumPy splits it."""
    if n < 0:
        raise ValueError(f"seed entropy must be non-negative, got {n}")
    out = [n & _MASK]
    n >>= 32
    while n:
        out.append(n & _MASK)
        n >>= 32
    return out


def seed_sequence_words(prefix: Sequence[int], *columns: np.ndarray, n_words: int = 1) -> np.ndarray:
    """``np.random.SeedSequence([*prefix, c0[i], c1[i], ...]).generate_state(n_words)`` for every
    ``i``: uint32 [N, n_words]. ``prefix``: non-negative Python ints shared by every entry;
    ``columns``: equal-length arrays of non-negative integers below 2**32 (one word each)."""
    cols = [np.asarray(c).astype(np.int64).ravel() for c in columns]
    n = len(cols[0]) if cols else 1
    if any(len(c) != n for c in cols):
        raise ValueError("the columns must have one length")
    if any(((c < 0) | (c > _MASK)).any() for c in cols):
        raise ValueError("column entries must lie in 0 .. 2**32 - 1")
    with np.errstate(over="ignore"):
        entropy = [np.full(n, w, np.uint32) for p in prefix for w in _words(int(p))]
        entropy += [c.astype(np.uint32) for c in cols]  # empty: the pool is hashed from zeros, as NumPy's
        hash_const = np.uint32(_INIT_A)
        mult_a, shift = np.uint32(_MULT_A), np.uint32(_SHIFT)
        mix_l, mix_r = np.uint32(_MIX_L), np.uint32(_MIX_R)

        def hashmix(value: np.ndarray) -> np.ndarray:
            nonlocal hash_const
            value = value ^ hash_const
            hash_const = hash_const * mult_a
            value = value * hash_const
            return value ^ (value >> shift)

        def mix(x: np.ndarray, y: np.ndarray) -> np.ndarray:
            r = mix_l * x - mix_r * y
            return r ^ (r >> shift)

        zero = np.zeros(n, np.uint32)
        pool = [hashmix(entropy[i] if i < len(entropy) else zero) for i in range(_POOL)]
        for src in range(_POOL):
            for dst in range(_POOL):
                if src != dst:
                    pool[dst] = mix(pool[dst], hashmix(pool[src]))
        for src in range(_POOL, len(entropy)):
            for dst in range(_POOL):
                pool[dst] = mix(pool[dst], hashmix(entropy[src]))
        out = np.empty((n, n_words), np.uint32)
        hash_b, mult_b = np.uint32(_INIT_B), np.uint32(_MULT_B)
        for i in range(n_words):
            v = pool[i % _POOL] ^ hash_b
            hash_b = hash_b * mult_b
            v = v * hash_b
            out[:, i] = v ^ (v >> shift)
    return out
