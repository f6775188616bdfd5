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

import math
from functools import lru_cache

import numpy as np

_MASK = 0xFFFFFFFFFFFFFFFF
_M1_INT, _M2_INT, _GOLDEN_INT = 0xBF58476D1CE4E5B9, 0x94D049BB133111EB, 0x9E3779B97F4A7C15
_M1 = np.uint64(_M1_INT)
_M2 = np.uint64(_M2_INT)
_GOLDEN = np.uint64(_GOLDEN_INT)
_S30, _S27, _S31, _S11 = (np.uint64(x) for x in (30, 27, 31, 11))
_TO_UNIT = 2.0**-53


def _mix_inplace(x: np.ndarray) -> np.ndarray:
    """SplitMix64's finaliser on a uint64 array, in place (no temporaries but one)."""
    t = np.right_shift(x, _S30)
    x ^= t
    x *= _M1
    np.right_shift(x, _S27, out=t)
    x ^= t
    x *= _M2
    np.right_shift(x, _S31, out=t)
    x ^= t
    return x


def mix(x: np.ndarray) -> np.ndarray:
    """SplitMix64 finaliser (a bijection on uint64 with good avalanche)."""
    x = np.asarray(x, dtype=np.uint64)
    if x.ndim == 0:
        return np.uint64(_mix_int(int(x)))
    return _mix_inplace(x.copy())


def _mix_int(x: int) -> int:
    x = ((x ^ (x >> 30)) * _M1_INT) & _MASK
    x = ((x ^ (x >> 27)) * _M2_INT) & _MASK
    return x ^ (x >> 31)


@lru_cache(maxsize=4096)
def _tag(t: int) -> np.uint64:
    """mix(t * GOLDEN + GOLDEN) of a tag, in exact 64-bit integer arithmetic."""
    return np.uint64(_mix_int(((t & _MASK) * _GOLDEN_INT + _GOLDEN_INT) & _MASK))


def derive(keys: np.ndarray | int, *tags: int) -> np.ndarray:
    """A new key per row from `keys` and integer tags (step, stream, agent...)."""
    k = np.asarray(keys, dtype=np.uint64)
    if k.ndim == 0:
        x = int(k)
        for t in tags:
            x = _mix_int(x ^ int(_tag(int(t))))
        return np.uint64(x)
    for t in tags:
        k = _mix_inplace(k ^ _tag(int(t)))
    return k


def seed_keys(seed: int, rows: np.ndarray | int) -> np.ndarray:
    """Keys for rows 0..rows-1 (or the given row ids) of a run seeded with `seed`."""
    rows = np.arange(rows) if np.isscalar(rows) else np.asarray(rows)
    return derive(np.full(rows.shape, seed & _MASK, dtype=np.uint64), 0x5EED, 0) ^ mix(
        rows.astype(np.uint64) + _GOLDEN
    )


@lru_cache(maxsize=256)
def _counters(size: int) -> np.ndarray:
    with np.errstate(over="ignore"):
        c = np.arange(size, dtype=np.uint64) * _GOLDEN
    c.setflags(write=False)
    return c


def uniform(keys: np.ndarray, stream: int, shape: tuple[int, ...]) -> np.ndarray:
    """Uniforms in [0, 1) of shape keys.shape + shape; row r depends only on keys[r]."""
    keys = np.asarray(keys, dtype=np.uint64)
    size = math.prod(shape)
    base = derive(keys, stream)
    x = np.add(base.reshape(-1, 1), _counters(size))
    _mix_inplace(x)
    x >>= _S11
    u = x.astype(np.float64)
    u *= _TO_UNIT
    return u.reshape(keys.shape + tuple(shape))


def uniforms(keys: np.ndarray, draws: list[tuple[int, tuple[int, ...]]]) -> list[np.ndarray]:
    """`[uniform(keys, stream, shape) for stream, shape in draws]`, the very same numbers, hashed
    in one pass over all of them (fewer, larger array operations for small batches)."""
    keys = np.asarray(keys, dtype=np.uint64)
    sizes = [math.prod(shape) for _, shape in draws]
    base = keys.reshape(-1, 1) ^ np.array([_tag(s) for s, _ in draws], dtype=np.uint64)
    _mix_inplace(base)  # derive(keys, stream) for every stream: [rows, streams]
    x = np.repeat(base, sizes, axis=1)
    x += np.concatenate([_counters(s) for s in sizes])
    _mix_inplace(x)
    x >>= _S11
    u = x.astype(np.float64)
    u *= _TO_UNIT
    out, start = [], 0
    for (_, shape), size in zip(draws, sizes, strict=True):
        out.append(u[:, start:start + size].reshape(keys.shape + tuple(shape)))
        start += size
    return out


def uniform_at(keys: np.ndarray, stream: int, rows: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """`uniform(keys, stream, shape)` at the given (row, flat position) pairs only: the very same
    numbers, without drawing the rest (for draws that matter in a few places only)."""
    base = derive(np.asarray(keys, dtype=np.uint64), stream)
    with np.errstate(over="ignore"):
        x = base[rows] + np.asarray(positions, dtype=np.uint64) * _GOLDEN
    _mix_inplace(x)
    x >>= _S11
    u = x.astype(np.float64)
    u *= _TO_UNIT
    return u


def categorical(u: np.ndarray, probs: np.ndarray) -> np.ndarray:
    """Inverse-CDF draw: index into the last axis of `probs` for uniforms `u` (shape probs.shape[:-1])."""
    cdf = np.cumsum(probs, axis=-1)
    idx = (u[..., None] >= cdf[..., :-1]).sum(-1)
    # Rounding can leave the cdf a hair below 1 before trailing zeros (e.g. 0.47 + 0.53);
    # a u above it must not land on a zero-probability index.
    last = probs.shape[-1] - 1 - np.argmax(probs[..., ::-1] > 0, axis=-1)
    return np.minimum(idx, last)


def cdf_table(probs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A table of distributions (last axis) prepared for `categorical_cdf`: the running sums
    but the last, and the last index of non-zero probability."""
    cdf = np.ascontiguousarray(np.cumsum(probs, axis=-1)[..., :-1])
    last = probs.shape[-1] - 1 - np.argmax(probs[..., ::-1] > 0, axis=-1)
    return cdf, last


def categorical_cdf(u: np.ndarray, cdf: np.ndarray, last: np.ndarray) -> np.ndarray:
    """`categorical(u, probs)` for rows given as `cdf_table(probs)` rows: the very same draw."""
    return np.minimum((u[..., None] >= cdf).sum(-1), last)
