"""Counter-based random numbers: every draw is a pure function of (key, stream, index).

Why not one `np.random.Generator`: a sweep stacks K teams (and E episodes) in
one batch, and a team must see exactly the draws it would see trained alone
with the same seed. With a shared sequential generator the draws of a team
would depend on what else is in the batch. Here each batch row carries its own
64-bit key, derived from (seed, episode), and a draw hashes
(key, stream, position) with SplitMix64's finaliser; rows never interact, and
the whole batch is drawn with a handful of vectorised uint64 operations.
"""

from __future__ import annotations

import numpy as np

_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_S30, _S27, _S31, _S11 = (np.uint64(x) for x in (30, 27, 31, 11))
_TO_UNIT = 2.0**-53


def mix(x: np.ndarray) -> np.ndarray:
    """SplitMix64 finaliser (a bijection on uint64 with good avalanche)."""
    with np.errstate(over="ignore"):
        x = (x ^ (x >> _S30)) * _M1
        x = (x ^ (x >> _S27)) * _M2
        return x ^ (x >> _S31)


def derive(keys: np.ndarray | int, *tags: int) -> np.ndarray:
    """A new key per row from `keys` and integer tags (step, stream, agent...)."""
    k = np.asarray(keys, dtype=np.uint64)
    with np.errstate(over="ignore"):
        for t in tags:
            k = mix(k ^ mix(np.uint64(t & 0xFFFFFFFFFFFFFFFF) * _GOLDEN + _GOLDEN))
    return k


def seed_keys(seed: int, rows: np.ndarray | int) -> np.ndarray:
    """Keys for rows 0..rows-1 (or the given row ids) of a run seeded with `seed`."""
    rows = np.arange(rows) if np.isscalar(rows) else np.asarray(rows)
    return derive(np.full(rows.shape, seed & 0xFFFFFFFFFFFFFFFF, dtype=np.uint64), 0x5EED, 0) ^ mix(
        rows.astype(np.uint64) + _GOLDEN
    )


def uniform(keys: np.ndarray, stream: int, shape: tuple[int, ...]) -> np.ndarray:
    """Uniforms in [0, 1) of shape keys.shape + shape; row r depends only on keys[r]."""
    keys = np.asarray(keys, dtype=np.uint64)
    size = int(np.prod(shape)) if shape else 1
    base = derive(keys, stream)
    ctr = np.arange(size, dtype=np.uint64)
    with np.errstate(over="ignore"):
        x = mix(base.reshape(-1, 1) + ctr * _GOLDEN)
    return ((x >> _S11).astype(np.float64) * _TO_UNIT).reshape(keys.shape + tuple(shape))


def categorical(u: np.ndarray, probs: np.ndarray) -> np.ndarray:
    """Inverse-CDF draw: index into the last axis of `probs` for uniforms `u` (shape probs.shape[:-1])."""
    cdf = np.cumsum(probs, axis=-1)
    idx = (u[..., None] >= cdf[..., :-1]).sum(-1)
    # Rounding can leave the cdf a hair below 1 before trailing zeros (e.g. 0.47 + 0.53);
    # a u above it must not land on a zero-probability index.
    last = probs.shape[-1] - 1 - np.argmax(probs[..., ::-1] > 0, axis=-1)
    return np.minimum(idx, last)
