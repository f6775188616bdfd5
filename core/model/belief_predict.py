"""The predict step of Eq. 2 on level-major beliefs (core/model/beliefs.py's layout and fast paths).

    bbar(l') = sum_l b(l) T(l -> l' | capability known at the house, context)

Fire context: P(a line neighbour burns) from the agent's own belief; rescue context: the same
house's fire belief. Columns (agent, house) with no known capability share one dense product;
the few with k > 0 are grouped by k (docs/performance.md). core/model/beliefs.py re-exports all of it.
"""

from __future__ import annotations

import numpy as np

from core.model.tables import FIRE, RESCUE, Tables


def uniform_prior(x, u, L: int, mixture: bool = False):
    """Eq. 2's uniform prior on a predicted probability x (a float or an array; u broadcasts):
    (x + u) / (1 + L u), the paper's form, or (mixture) e^-u x + (1 - e^-u) / L, u a forgetting rate per
    step. The one formula: the numpy update (beliefs.py), the compiled kernels (kernels.py, jitted) and
    the loop reference (reference.py) all call it."""
    if mixture:
        return np.exp(-u) * x - np.expm1(-u) / L
    return (x + u) / (1.0 + L * u)


class _Derived:
    """Tables rearranged for the batched update, built once per Tables object.

    fire2[k]  [2L, L]  rows m: T_fire[k, nb=0, :, m], then T_fire[k, nb=1, :, m]: fire2[k] @ b gives both contexts.
    rescue_c[k] [P, F]  the rescue table by its non-zero diagonals: row (o, l) holds T_rescue[k, :, l, l + o]
                        over the fire level f, so rescue_c[k] @ b_fire is each row's expected transition
                        along diagonal o; `rescue_diag` lists (o, first l, last l + 1, first row) per diagonal.
    """

    def __init__(self, t: Tables):
        L = t.levels
        self.L = L
        self.fire2 = np.ascontiguousarray(np.concatenate([t.fire[:, 0], t.fire[:, 1]], axis=-1).transpose(0, 2, 1))
        nz = (t.rescue != 0).any(axis=(0, 1))  # [l, m] entries some table has
        rows, self.rescue_diag = [], []
        for o in range(-(L - 1), L):
            ls = [l for l in range(max(0, -o), min(L, L - o)) if nz[l, l + o]]
            if ls:
                lo, hi = ls[0], ls[-1] + 1
                self.rescue_diag.append((o, lo, hi, len(rows)))
                rows.extend((l, l + o) for l in range(lo, hi))
        ls, ms = (np.array(x) for x in zip(*rows, strict=True))
        self.rescue_c = np.ascontiguousarray(t.rescue[:, :, ls, ms].transpose(0, 2, 1))  # [K, P, F]
        r0 = t.rescue[0]
        self.rescue0_identity = bool((r0 == np.eye(L)).all())  # no capability: rescue never changes


def derived(tables: Tables) -> _Derived:
    d = tables.__dict__.get("_derived")
    if d is None:
        d = _Derived(tables)
        object.__setattr__(tables, "_derived", d)  # a cache on a frozen dataclass; not a field
    return d


# ---------------------------------------------------------------- layout

def to_lm(belief: np.ndarray) -> np.ndarray:
    """[B, n, p, D, L] (or [R, p, D, L]) -> level-major [D, L, p, B*n], contiguous."""
    p, D, L = belief.shape[-3:]
    return np.ascontiguousarray(belief.reshape(-1, p, D, L).transpose(2, 3, 1, 0))


def from_lm(lm: np.ndarray, lead: tuple[int, ...]) -> np.ndarray:
    """Level-major [D, L, p, R] -> [*lead, p, D, L] with prod(lead) = R, contiguous."""
    D, L, p, R = lm.shape
    out = np.empty((R, p, D, L))
    np.copyto(out, lm.transpose(3, 2, 0, 1))
    return out.reshape(tuple(lead) + (p, D, L))


def neighbour_burning_prob(p_zero: np.ndarray) -> np.ndarray:
    """P(at least one line neighbour burns) from P(fire = 0) per house, last axis houses."""
    ones = np.ones(p_zero.shape[:-1] + (1,))
    left = np.concatenate([ones, p_zero[..., :-1]], axis=-1)
    right = np.concatenate([p_zero[..., 1:], ones], axis=-1)
    return 1.0 - left * right


def _neighbour_burning_lm(b0: np.ndarray) -> np.ndarray:
    """The same on a house-major [p, R] array of P(fire = 0): 1 - b(h-1) b(h+1)."""
    all_out = np.ones_like(b0)
    all_out[1:] = b0[:-1]
    all_out[:-1] *= b0[1:]
    return 1.0 - all_out


def _mm(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a @ b for the small products of the update, computed by torch into a numpy array.

    Why torch: its thread count (torch.set_num_threads) is the one knob htlab's learner,
    workers and bench already set. numpy's OpenBLAS keeps its own threads, and on a shared
    machine they spin against other processes: the same [10, 5] @ [5, 32768] product then
    takes ten times as long (docs/performance.md)."""
    import torch

    out = np.empty((a.shape[0], b.shape[1]))
    torch.matmul(torch.from_numpy(a), torch.from_numpy(np.ascontiguousarray(b)), out=torch.from_numpy(out))
    return out


def _grouped_matmul(mats: np.ndarray, k: np.ndarray, x: np.ndarray) -> np.ndarray:
    """y[:, c] = mats[k[c]] @ x[:, c] for every column c, as one matrix product per distinct k:
    the most common k over all columns, then the others over their own columns."""
    if x.shape[1] <= 256:  # few columns: each column's own matrix, gathered, beats a product per k
        return np.einsum("mij,jm->im", mats[k], x)
    counts = np.bincount(k, minlength=mats.shape[0])
    present = np.flatnonzero(counts)
    big = present[np.argmax(counts[present])]
    y = _mm(mats[big], x)
    for kv in present:
        if kv != big:
            sel = np.flatnonzero(k == kv)
            y[:, sel] = _mm(mats[kv], x[:, sel])
    return y


def _rescue_columns(dv: _Derived, x: np.ndarray, k: np.ndarray, out: np.ndarray) -> None:
    """out[m] = sum_l b_rescue[l] sum_f b_fire[f] T_rescue[k, f, l, m] per column, diagonal by diagonal."""
    c = _grouped_matmul(dv.rescue_c, k, x[FIRE])  # [P, m]
    br = x[RESCUE]
    out[:] = 0.0
    for o, lo, hi, row in dv.rescue_diag:
        v = c[row:row + hi - lo]
        v *= br[lo:hi]
        out[lo + o:hi + o] += v


def _predict_columns(dv: _Derived, x: np.ndarray, k: np.ndarray, p_nb: np.ndarray) -> np.ndarray:
    """The predict step for single columns (agent, house) with known capability k [D, m]:
    x [D, L, m] their beliefs, p_nb [m] P(a neighbour burns). Returns [D, L, m]."""
    D, L, m = x.shape
    out = np.empty_like(x)
    y = _grouped_matmul(dv.fire2, k[FIRE], x[FIRE])
    np.multiply(y[:L], 1.0 - p_nb, out=out[FIRE])
    y[L:] *= p_nb
    out[FIRE] += y[L:]
    if D > 1:
        _rescue_columns(dv, x, k[RESCUE], out[RESCUE])
    return out


def _predict_k0(dv: _Derived, lm: np.ndarray, p_nb: np.ndarray) -> np.ndarray:
    """The predict step of every column as if no capability were known there: [D, L, p*R]."""
    D, L, p, R = lm.shape
    M = p * R
    b = lm.reshape(D, L, M)
    out = np.empty((D, L, M))
    y = _mm(dv.fire2[0], b[FIRE])
    np.multiply(y[:L], 1.0 - p_nb, out=out[FIRE])
    y[L:] *= p_nb
    out[FIRE] += y[L:]
    if D > 1:
        if dv.rescue0_identity:
            out[RESCUE] = b[RESCUE]
        else:
            _rescue_columns(dv, b, np.zeros(M, dtype=np.int64), out[RESCUE])
    return out


def predict_lm(lm: np.ndarray, known_k: np.ndarray, tables: Tables, inert: np.ndarray) -> np.ndarray:
    """Predict step on a level-major belief [D, L, p, R] with known capability [D, p, R] (ints):
    every column with k = 0 (one dense product), then the columns with k > 0 redone with theirs."""
    dv = derived(tables)
    D, L, p, R = lm.shape
    M = p * R
    p_nb = _neighbour_burning_lm(lm[FIRE, 0]).reshape(M)
    out = _predict_k0(dv, lm, p_nb)
    k = known_k.reshape(D, M)
    cols = np.flatnonzero(k.any(0))
    if len(cols):
        out[:, :, cols] = _predict_columns(dv, lm.reshape(D, L, M)[:, :, cols], k[:, cols], p_nb[cols])
    out = out.reshape(D, L, p, R)
    if inert.any():
        out[:, :, inert] = lm[:, :, inert]
    return out


def predict(belief: np.ndarray, known_k: np.ndarray, tables: Tables, inert: np.ndarray) -> np.ndarray:
    """belief [..., p, D, L], known_k [..., p, D] int; inert [p] bool houses predicted unchanged."""
    p, D, L = belief.shape[-3:]
    lm = to_lm(np.asarray(belief, dtype=np.float64))
    kk = np.minimum(np.asarray(known_k).reshape(-1, p, D).transpose(2, 1, 0), tables.kmax)
    return from_lm(predict_lm(lm, kk, tables, np.asarray(inert, dtype=bool)), belief.shape[:-3])
