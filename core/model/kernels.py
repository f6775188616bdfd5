"""Compiled kernels (numba): the belief update and the learner's Adam step.

`update_lm` is Eq. 2 on a level-major belief `[D, L, p, R]`, the same function as
`beliefs.update_lm`, whose numpy code stays the reference (tests/core/test_kernels.py: equal to
1e-10 on random inputs), in two passes instead of about fifteen numpy array operations: the k = 0
prediction of every column along contiguous rows, then agent by agent the columns it has news of
(docs/performance.md). It implements the original model (beliefs.update_lm's default options);
beliefs.py calls it through `dispatch_ok` only for the option values it implements and runs the
numpy code for any other.

`adam` is one Adam step in one pass over a parameter tensor (core/qnet.StackedAdam).

HTLAB_KERNELS=numpy forces the numpy reference everywhere (read at each call, so tests can set
it); without numba installed the reference is used as well. `cache=True`: numba compiles once
per machine (into __pycache__) and later processes load the machine code.
"""

from __future__ import annotations

import importlib.util
import os
import threading

import numpy as np

from core.model.belief_predict import uniform_prior

ENV = "HTLAB_KERNELS"  # "numpy": the reference path; anything else (or unset): the compiled kernel
TINY = 1e-300  # the same constant as core.model.beliefs
HAVE_NUMBA = importlib.util.find_spec("numba") is not None  # a dependency; without it only speed is lost

# The option values of beliefs.update_lm the kernel implements (name -> the values it computes).
# An option not named here, or another value, is computed by the numpy reference.
IMPLEMENTS: dict[str, tuple] = {}


def enabled() -> bool:
    return HAVE_NUMBA and os.environ.get(ENV, "").strip().lower() != "numpy"


def dispatch_ok(**options) -> bool:
    """Whether beliefs.update_lm may hand its call to `update_lm`: the kernel is enabled and every
    option given has a value it implements (unknown options: no)."""
    return enabled() and all(k in IMPLEMENTS and v in IMPLEMENTS[k] for k, v in options.items())


# compiled (or loaded from numba's cache) on first use: importing numba costs 0.2-0.5 s
_JITTED = ("uniform_prior", "_predict", "_predict_all", "_times_reports", "_update_lm", "_adam")
_ready = False
_lock = threading.Lock()


def _compile() -> None:
    global _ready
    with _lock:  # threads stepping envs at once (htlab bench --threads 2) must not jit a function twice
        if _ready:
            return
        import numba

        g = globals()
        for name in _JITTED:  # callees first: a jitted function resolves the others as globals
            # error_model="numpy": a float division is IEEE's, with no zero check (the Python model raises
            # ZeroDivisionError, a branch per division that kept LLVM from vectorising Adam's loop: 4.4x
            # slower). Every division here has a non-zero denominator, so results are the same bit for bit.
            g[name] = numba.njit(cache=True, nogil=True, error_model="numpy")(g[name])
        _ready = True


def _predict(bf, br, D, L, kf, kr, p_nb, fire, rescue_c, diag, rescue0_identity, inert_h, u_r, pred):
    """pred[d, :] = the prediction (with the prior) of a belief bf (fire), br (rescue) about one house."""
    if inert_h:
        for m in range(L):
            pred[0, m] = bf[m]
            if D > 1:
                pred[1, m] = br[m]
    else:
        for m in range(L):  # fire: both neighbour contexts, mixed by P(a neighbour burns)
            a = 0.0
            b = 0.0
            for l in range(L):
                a += bf[l] * fire[kf, 0, l, m]
                b += bf[l] * fire[kf, 1, l, m]
            pred[0, m] = a * (1.0 - p_nb) + b * p_nb
        if D > 1:
            if kr == 0 and rescue0_identity:
                for m in range(L):
                    pred[1, m] = br[m]
            else:  # along the rescue table's non-zero diagonals (beliefs._Derived: rescue_c, rescue_diag)
                for m in range(L):
                    pred[1, m] = 0.0
                for q in range(diag.shape[0]):
                    o, lo, hi, row = diag[q, 0], diag[q, 1], diag[q, 2], diag[q, 3]
                    for l in range(lo, hi):
                        c = 0.0
                        for f in range(L):
                            c += rescue_c[kr, row + l - lo, f] * bf[f]
                        pred[1, l + o] += c * br[l]
    if u_r != 0.0:
        for d in range(D):
            for m in range(L):
                pred[d, m] = uniform_prior(pred[d, m], u_r, L, False)


def _predict_all(lm, fire, u, inert, rescue0_identity, out, pnb):
    """Every column as if no capability were known there (k = 0), with the prior: along contiguous rows
    of agents, table entries that are zero skipped (vectorised by LLVM)."""
    D, L, p, R = lm.shape
    any_u = False
    for r in range(R):
        if u[r] != 0.0:
            any_u = True
    for h in range(p):
        if inert[h]:
            for d in range(D):
                for m in range(L):
                    for r in range(R):
                        out[d, m, h, r] = lm[d, m, h, r]
        else:
            for r in range(R):  # 1 - P(left neighbour at 0) P(right neighbour at 0), from the old belief
                left = lm[0, 0, h - 1, r] if h > 0 else 1.0
                right = lm[0, 0, h + 1, r] if h < p - 1 else 1.0
                pnb[r] = 1.0 - left * right
            for m in range(L):
                for r in range(R):
                    out[0, m, h, r] = 0.0
                for l in range(L):
                    t0 = fire[0, 0, l, m]
                    t1 = fire[0, 1, l, m]
                    if t0 != 0.0 or t1 != 0.0:
                        for r in range(R):
                            out[0, m, h, r] += lm[0, l, h, r] * (t0 * (1.0 - pnb[r]) + t1 * pnb[r])
            if D > 1 and rescue0_identity:
                for m in range(L):
                    for r in range(R):
                        out[1, m, h, r] = lm[1, m, h, r]
        if any_u:
            for d in range(D):
                for m in range(L):
                    for r in range(R):
                        out[d, m, h, r] = uniform_prior(out[d, m, h, r], u[r], L, False)


def _times_reports(v, lik, col, here, r, n, d, L):
    """v[m] *= the likelihood of every report about the house (demand d), senders in order."""
    for j in range(n):
        if here[j]:
            c = col[r * n + j, d]
            for m in range(L):
                v[m] *= lik[d, m, c]


def _update_lm(lm, assign, caps, u, known, lik, col, fire, rescue_c, diag, rescue0_identity, inert, out):
    """The k = 0 prediction of every column (`_predict_all`), then agent by agent the columns it has
    news of (and, if the k = 0 rescue table is not the identity, every column's rescue) in full."""
    D, L, p, R = lm.shape
    n = assign.shape[1]
    K = fire.shape[0]
    _predict_all(lm, fire, u, inert, rescue0_identity, out, np.empty(R))
    pred = np.empty((D, L))
    bf = np.empty(L)
    br = np.empty(L)
    v = np.empty(L)
    fac = np.empty(L)
    here = np.empty(n, dtype=np.bool_)
    general_rescue = D > 1 and not rescue0_identity
    for r in range(R):
        b = r // n
        i = r - b * n
        for hh in range(p if general_rescue else n):
            # the houses with news: each known sender's, where it is the lowest known sender there
            if general_rescue:
                h = hh
                news = False
                for j in range(n):
                    if known[b, i, j] and assign[b, j] == h:
                        news = True
                if not news and inert[h]:
                    continue
            else:
                if not known[b, i, hh]:
                    continue
                h = assign[b, hh]
                lower = False
                for j in range(hh):
                    if known[b, i, j] and assign[b, j] == h:
                        lower = True
                if lower:
                    continue
                news = True
            kf = 0
            kr = 0
            for j in range(n):
                here[j] = known[b, i, j] and assign[b, j] == h
                if here[j]:
                    kf += caps[b, j, 0]
                    if D > 1:
                        kr += caps[b, j, 1]
            kf = min(kf, K - 1)
            kr = min(kr, K - 1)
            left = lm[0, 0, h - 1, r] if h > 0 else 1.0
            right = lm[0, 0, h + 1, r] if h < p - 1 else 1.0
            for m in range(L):
                bf[m] = lm[0, m, h, r]
                if D > 1:
                    br[m] = lm[1, m, h, r]
            _predict(bf, br, D, L, kf, kr, 1.0 - left * right, fire, rescue_c, diag, rescue0_identity, inert[h],
                     u[r], pred)
            if not news:
                for m in range(L):  # only the rescue was left to do
                    out[1, m, h, r] = pred[1, m]
                continue
            for d in range(D):  # Bayes' rule with every report about the house, senders in order
                for m in range(L):
                    v[m] = pred[d, m]
                _times_reports(v, lik, col, here, r, n, d, L)
                z = 0.0
                for m in range(L):
                    z += v[m]
                if z > TINY:
                    for m in range(L):
                        out[d, m, h, r] = v[m] / z
                    continue
                # apply_evidence's fallbacks: the likelihood alone, or the prediction if it rules out all
                for m in range(L):
                    fac[m] = 1.0
                _times_reports(fac, lik, col, here, r, n, d, L)
                lz = 0.0
                for m in range(L):
                    lz += fac[m]
                for m in range(L):
                    out[d, m, h, r] = fac[m] / lz if lz > TINY else pred[d, m]


def update_lm(lm: np.ndarray, assign: np.ndarray, caps: np.ndarray, u: np.ndarray, known: np.ndarray,
              lik, tables, dv, inert: np.ndarray) -> np.ndarray:
    """beliefs.update_lm (same arguments, dv = beliefs.derived(tables)). `lik` is the same callable; if it
    has the attributes `table` [D, L, C] and `col` [pairs, D] (lik(q)[d, l] = table[d, l, col[q, d]]), the
    kernel reads the table directly instead of asking it for every pair."""
    if not _ready:
        _compile()
    D, L, p, R = lm.shape
    B, n = assign.shape
    table = getattr(lik, "table", None)
    if table is None:  # any callable: asked once for every link pair
        table = np.ascontiguousarray(lik(np.arange(R * n)), dtype=np.float64)  # [D, L, R * n]
        col = np.broadcast_to(np.arange(R * n)[:, None], (R * n, D))
    else:  # a table lookup (core.model.env.step): the report on pair q about level l is table[d, l, col[q, d]]
        col = lik.col
    diag = getattr(dv, "_kernel_diag", None)
    if diag is None:
        diag = np.array(dv.rescue_diag, dtype=np.int64).reshape(-1, 4)
        dv._kernel_diag = diag
    out = np.empty((D, L, p, R))
    _update_lm(np.ascontiguousarray(lm, dtype=np.float64), np.ascontiguousarray(assign, dtype=np.int64),
               np.ascontiguousarray(caps, dtype=np.int64).reshape(B, n, -1),
               np.ascontiguousarray(u, dtype=np.float64).reshape(R), np.ascontiguousarray(known, dtype=np.bool_),
               np.ascontiguousarray(table, dtype=np.float64), np.ascontiguousarray(col, dtype=np.int64),
               tables.fire, dv.rescue_c, diag, bool(dv.rescue0_identity),
               np.ascontiguousarray(inert, dtype=np.bool_), out)
    return out


# ---------------------------------------------------------------- Adam

def _adam(p, g, m, v, w1, b2, omb2, bc2_sqrt, eps, neg_step):
    """One Adam step in one pass, elementwise in float32, in the order of torch's foreach Adam: m.lerp_(g, w1);
    v = v b2 + omb2 g g; p += neg_step m / (sqrt(v) / bc2_sqrt + eps). No fast-math, so an element's result
    does not depend on where it sits in the array (vector body or scalar tail): stacked == alone, bit for bit."""
    for q in range(p.shape[0]):
        gq = g[q]
        mq = m[q] + w1 * (gq - m[q])
        vq = v[q] * b2 + omb2 * gq * gq
        m[q] = mq
        v[q] = vq
        p[q] = p[q] + neg_step * mq / (np.sqrt(vq) / bc2_sqrt + eps)


def adam(p: np.ndarray, g: np.ndarray, m: np.ndarray, v: np.ndarray, lr: float, beta1: float, beta2: float,
         eps: float, step: float) -> None:
    """In place on flat float32 arrays (views of the torch tensors); the scalars as torch's Adam forms them."""
    if not _ready:
        _compile()
    f = np.float32
    bc1, bc2 = 1.0 - beta1**step, 1.0 - beta2**step
    _adam(p, g, m, v, f(1.0 - beta1), f(beta2), f(1.0 - beta2), f(bc2**0.5), f(eps), f(-(lr / bc1)))
