"""Batched belief update, Eq. 2, for B episodes x n agents x p houses x D demands.

An agent's belief is factored: one distribution over the L levels per house
and demand (docs/model.md, "Belief"). The update is

    predict   bbar = sum_l b(l) T(l -> l' | capability the agent knows of, context)
    prior     bbar = (bbar + u) / (1 + L u)     (u_form "mixture": e^-u bbar + (1 - e^-u) / L)
    evidence  b'  ∝ bbar * O(own z | l') * prod_j I(message_j | l')

with the fire context "a neighbour burns" and the rescue context "fire level
of the same house" taken from the agent's own belief, and houses it has no
news of predicted without the capability it did not hear about (unheard "last_known": with the
capability of the unheard senders at the house of their last header).

How it is computed fast (docs/performance.md):

- Internally a belief is held level-major, `lm[D, L, p, B*n]`: every array
  operation then runs over long contiguous rows of B*n agents instead of
  numpy's slow inner loops of L = 5 values. The env keeps this form between
  steps; `to_lm` / `from_lm` convert.
- Most (agent, house) rows have no known capability (k = 0): they are predicted
  with one dense matrix product. Only the rows an agent heard about (at most n
  per agent) have k > 0; they are sorted by k and each group is one small matrix
  product with that k's table, so no per-row L x L matrix is ever gathered.
- The evidence multiplies in sender by sender, only at the house each sender is at.
- Every formula is a sum of products of non-negative numbers, as in the loop
  reference, so small probabilities keep their relative precision and the
  batched update equals the reference to rounding (tests: 1e-10).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from core.model import kernels
from core.model.belief_predict import (  # noqa: F401 - the predict step (its own module); names kept here
    _Derived,
    _grouped_matmul,
    _mm,
    _neighbour_burning_lm,
    _predict_columns,
    _predict_k0,
    _rescue_columns,
    derived,
    from_lm,
    neighbour_burning_prob,
    predict,
    predict_lm,
    to_lm,
    uniform_prior,
)
from core.model.tables import FIRE, Tables

TINY = 1e-300
DEFAULTS = {"u_form": "additive", "u_scope": "all", "unheard": "absent"}  # update_lm's options: the original model


def apply_evidence(bbar: np.ndarray, likelihood: np.ndarray) -> np.ndarray:
    """Bayes' rule on the last axis. Evidence that the belief ruled out entirely
    (normaliser 0, possible with u = 0) falls back to the normalised likelihood:
    what was seen wins over what was predicted impossible. Evidence that rules
    out every level by itself (reports that contradict each other, impossible
    under the model unless corrupt_share = 0 or reliability = 1 meet inputs the
    env never produces) is ignored: the prediction is kept, so beliefs always sum to 1."""
    post = bbar * likelihood
    z = post.sum(-1, keepdims=True)
    lz = likelihood.sum(-1, keepdims=True)
    fallback = np.where(lz > TINY, likelihood / np.maximum(lz, TINY), bbar)
    return np.where(z > TINY, post / np.maximum(z, TINY), fallback)


def message_likelihood(obs_row: np.ndarray, reliability: np.ndarray, corrupt: np.ndarray, n_obs: int):
    """P(received z | l, message arrived) = rel O(z|l) + (1-rel) share / Z, up to a constant.

    obs_row [..., L] = O(z | l) of the sender's sensing for the received z;
    reliability, corrupt broadcast to [..., 1] (P(intact), P(corrupted))."""
    return reliability * obs_row + corrupt / n_obs


def link_columns(assign: np.ndarray, houses: int) -> np.ndarray:
    """[B, i, j]: the column of a level-major [.., p * B*n] array for receiver i's row at sender j's house."""
    B, n = assign.shape
    R = B * n
    return assign[:, None, :] * R + (np.arange(R).reshape(B, n, 1))


# lik(pairs) -> [D, L, m]: what the report on link pair (r * n + j) (receiver row r = b * n + i,
# sender j; j = i: the own observation) says about the levels at j's house.
Likelihood = Callable[[np.ndarray], np.ndarray]


def update_lm(lm: np.ndarray, assign: np.ndarray, caps: np.ndarray, u: np.ndarray, known: np.ndarray,
              lik: Likelihood, tables: Tables, inert: np.ndarray, *, u_form: str = "additive",
              u_scope: str = "all", unheard: str = "absent", assumed: np.ndarray | None = None) -> np.ndarray:
    """Eq. 2 on a level-major belief [D, L, p, B*n]; returns the new one.

    Every (agent, house) column is predicted with k = 0 and the prior added. The columns
    with news, one per house an agent heard about (its own included), are then done in full
    on their own: prediction with the capability known there, the prior, the evidence of
    every report about that house, Bayes' rule. Columns without news need no evidence and
    no normalising: the prediction of a distribution is one (to rounding).

    Options (the scenario's modelling choices, docs/model.md; the defaults are the original model):
    u_form "additive" (bbar + u) / (1 + L u) or "mixture" e^-u bbar + (1 - e^-u) / L; u_scope "all"
    (every column) or "news" (only columns with news); unheard "absent" or "last_known": then
    assumed [B, i, j] is the house of sender j's last header receiver i heard (-1: none), and
    senders not heard this step are counted there in the prediction."""
    dv = derived(tables)
    chosen = {k: v for k, v in (("u_form", u_form), ("u_scope", u_scope), ("unheard", unheard)) if v != DEFAULTS[k]}
    if kernels.dispatch_ok(**chosen):  # the compiled kernel (core/model/kernels.py); options only when not the default
        return kernels.update_lm(lm, assign, caps, u, known, lik, tables, dv, inert)
    D, L, p, R = lm.shape
    B, n = assign.shape
    M = p * R
    prior = _prior(u_form, L)
    # Link (b, i, j) reports on column cols[b, i, j]: receiver i's belief about sender j's house.
    cols = link_columns(assign, p)
    # j0[b, i, j]: the first sender receiver i heard at sender j's house; its link is that house's slot.
    j0 = np.broadcast_to(np.arange(n), (B, n, n)).copy()
    for j in range(1, n):
        for jp in range(j - 1, -1, -1):  # downwards: the lowest heard sender at the house wins
            at = known[:, :, jp] & (assign[:, jp] == assign[:, j])[:, None]
            j0[:, :, j] = np.where(at, jp, j0[:, :, j])
    first = known & (j0 == np.arange(n))
    slot = np.flatnonzero(first)  # link pair r * n + j, r = b * n + i
    r_s, j_s = np.divmod(slot, n)
    c_s = cols.reshape(-1)[slot]
    k_s = np.empty((D, len(slot)), dtype=np.int64)  # capability known at the slot's house
    w = known.reshape(-1)
    for d in range(D):
        k_s[d] = np.bincount(cols.reshape(-1), weights=w * np.repeat(caps[..., d], n, axis=0).reshape(-1),
                             minlength=M)[c_s]
    k_x = _assumed_capability(assumed, known, caps, M) if unheard == "last_known" else None

    # Prediction and prior: every column with k = 0, then the columns with news on their own.
    p_nb = _neighbour_burning_lm(lm[FIRE, 0]).reshape(M)
    post = _predict_k0(dv, lm, p_nb).reshape(D, L, p, R)
    if inert.any():
        post[:, :, inert] = lm[:, :, inert]
    if k_x is not None:  # columns without news where an unheard sender is assumed: predicted with it
        k_s += k_x[:, c_s]
        xc = np.flatnonzero(k_x.any(0) & ~np.isin(np.arange(M), c_s) & ~np.repeat(inert, R))
        if len(xc):
            post.reshape(D, L, M)[:, :, xc] = _predict_columns(dv, np.take(lm.reshape(D, L, M), xc, axis=2),
                                                               k_x[:, xc], p_nb[xc])
    x = np.take(lm.reshape(D, L, M), c_s, axis=2)  # [D, L, m]
    news = _predict_columns(dv, x, k_s, p_nb[c_s])
    inert_s = inert[c_s // R]
    if inert_s.any():
        news[:, :, inert_s] = x[:, :, inert_s]
    u_s = None
    if (u != 0).any():
        u_r = u.reshape(R)
        if u_scope == "all":
            prior(post, u_r)
        u_s = u_r[r_s]
        prior(news, u_s)

    # Evidence: the report of the slot's own sender, then those of other heard senders at the house
    # (in rounds: a house may have several).
    news *= lik(slot)
    dup = np.flatnonzero(known & ~first)
    if dup.size:
        pos = np.empty(R * n, dtype=np.int64)
        pos[slot] = np.arange(len(slot))
        tgt = pos[dup - dup % n + j0.reshape(-1)[dup]]
        while dup.size:
            _, once = np.unique(tgt, return_index=True)
            news[:, :, tgt[once]] *= lik(dup[once])
            rest = np.ones(len(dup), dtype=bool)
            rest[once] = False
            dup, tgt = dup[rest], tgt[rest]
    z = news.sum(1)  # [D, m]
    ok = z > TINY
    if ok.all():
        news /= z[:, None]
    else:
        np.divide(news, z[:, None], out=news, where=ok[:, None])

        def bbar(ss):  # the prediction with the prior, again, for a few slots
            v = _predict_columns(dv, x[:, :, ss], k_s[:, ss], p_nb[c_s[ss]])
            v[:, :, inert_s[ss]] = x[:, :, ss][:, :, inert_s[ss]]
            if u_s is not None:
                prior(v, u_s[ss])
            return v

        def here(ss):  # [len(ss), n]: the senders whose reports are about slot ss's house
            b_s, jj = r_s[ss] // n, j_s[ss]
            return known.reshape(R, n)[r_s[ss]] & (assign[b_s] == assign[b_s, jj][:, None])

        _fallbacks(news, bbar, ~ok, here, r_s, lik)
    post.reshape(D, L, M)[:, :, c_s] = news
    return post


def _prior(u_form: str, L: int) -> Callable[[np.ndarray, np.ndarray], None]:
    """The uniform prior of the form (belief_predict.uniform_prior), applied in place to x [..., m] with
    one u per column [m]."""
    if u_form not in ("additive", "mixture"):
        raise ValueError(f"u_form: must be one of additive, mixture, got {u_form!r}")
    mixture = u_form == "mixture"

    def prior(x, u_c):
        x[...] = uniform_prior(x, u_c, L, mixture)

    return prior


def _assumed_capability(assumed: np.ndarray, known: np.ndarray, caps: np.ndarray, M: int) -> np.ndarray:
    """[D, p * R]: the capability of senders not heard this step at the house of their last header
    (assumed [B, i, j], -1: never heard), per column (house h, receiver row r) h * R + r."""
    B, n = known.shape[:2]
    R = B * n
    use = (~known) & (np.asarray(assumed) >= 0)
    b, i, j = np.nonzero(use)
    col = np.asarray(assumed)[use] * R + b * n + i
    out = np.zeros((caps.shape[-1], M), dtype=np.int64)
    for d in range(caps.shape[-1]):
        out[d] = np.bincount(col, weights=caps[b, j, d], minlength=M).astype(np.int64)
    return out


def _fallbacks(news, bbar, bad, here_s, r_s, lik) -> None:
    """Rare: the evidence ruled out every level the prediction allowed (possible with u = 0).
    Those columns get apply_evidence's rules on the prediction and the full likelihood product."""
    dd, ss = np.nonzero(bad)
    pred = bbar(ss)  # [D, L, m]
    factor = np.ones((len(ss), news.shape[1]))
    here_ss = here_s(ss)
    n = here_ss.shape[1]
    for j in range(n):
        h = here_ss[:, j]
        if h.any():
            lj = lik(r_s[ss[h]] * n + j)  # [D, L, m']
            factor[h] *= lj[dd[h], :, np.arange(h.sum())]
    news[dd, :, ss] = apply_evidence(pred[dd, :, np.arange(len(ss))], factor)


def update(
    belief: np.ndarray,
    assign: np.ndarray,
    caps: np.ndarray,
    sensing: np.ndarray,
    u: np.ndarray,
    own_obs: np.ndarray,
    heard: np.ndarray,
    heard_obs: np.ndarray,
    sender_rel: np.ndarray,
    sender_corrupt: np.ndarray,
    tables: Tables,
    inert: np.ndarray,
    **options,
) -> np.ndarray:
    """One Eq. 2 update for every agent of every episode.

    belief [B,n,p,D,L]; assign [B,n] houses; caps [B,n,D] fire/rescue capability;
    sensing [B,n]; u [B,n]; own_obs [B,n,D]; heard [B,i,j] True if receiver i got
    sender j's message; heard_obs [B,i,j,D] the observation it carried;
    sender_rel, sender_corrupt [B,n] the sender's P(intact), P(corrupted);
    options: update_lm's (u_form, u_scope, unheard, assumed).
    """
    B, n, p, D, L = belief.shape
    eye = np.eye(n, dtype=bool)
    known = heard | eye  # own assignment is always known
    d_idx = np.arange(D)
    z = np.where(eye[None, :, :, None], own_obs[:, None, :, :], heard_obs)  # [B,i,j,D]
    sens_j = np.broadcast_to(sensing[:, None, :, None], z.shape)
    obs_rows = tables.obs[d_idx, sens_j, :, z]  # [B,i,j,D,L]
    rel = np.where(eye[None], 1.0, sender_rel[:, None, :])[..., None, None]
    cor = np.where(eye[None], 0.0, sender_corrupt[:, None, :])[..., None, None]
    lik = message_likelihood(obs_rows, rel, cor, tables.n_obs)
    lik = np.where(known[..., None, None], lik, 1.0)
    lik_pairs = lik.reshape(B * n * n, D, L)
    post = update_lm(to_lm(belief), np.asarray(assign), caps, np.asarray(u, dtype=float), known,
                     lambda pairs: lik_pairs[pairs].transpose(1, 2, 0), tables, np.asarray(inert, dtype=bool),
                     **options)
    return from_lm(post, (B, n))
