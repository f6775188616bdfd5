"""Batched belief update, Eq. 2, for B episodes x n agents x p houses x D demands.

An agent's belief is factored: one distribution over the L levels per house
and demand (docs/model.md, "Belief"). The update is

    predict   bbar = sum_l b(l) T(l -> l' | capability the agent knows of, context)
    prior     bbar = (bbar + u) / (1 + L u)
    evidence  b'  ∝ bbar * O(own z | l') * prod_j I(message_j | l')

with the fire context "a neighbour burns" and the rescue context "fire level
of the same house" taken from the agent's own belief, and houses it has no
news of predicted without the capability it did not hear about.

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

from .tables import FIRE, RESCUE, Tables

TINY = 1e-300


class _Derived:
    """Tables rearranged for the batched update, built once per Tables object.

    fire2[k]   [2L, L]    rows m: T_fire[k, nb=0, :, m], then T_fire[k, nb=1, :, m]: fire2[k] @ b gives both contexts
    rescue2[k] [F*L, L]   rescue2[k][f*L + m, l] = T_rescue[k, f, l, m]
    """

    def __init__(self, t: Tables):
        K, L = t.fire.shape[0], t.levels
        self.L = L
        self.fire2 = np.ascontiguousarray(np.concatenate([t.fire[:, 0], t.fire[:, 1]], axis=-1).transpose(0, 2, 1))
        self.rescue2 = np.ascontiguousarray(t.rescue.transpose(0, 1, 3, 2).reshape(K, L * L, L))
        r0 = t.rescue[0]
        self.rescue0_const = bool((r0 == r0[:1]).all())  # no capability: the same matrix for every fire level
        self.rescue0_identity = self.rescue0_const and bool((r0[0] == np.eye(L)).all())
        self.rescue0_t = np.ascontiguousarray(r0[0].T)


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


def _grouped_matmul(mats: np.ndarray, k: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """y[:, c] = mats[k[c]] @ x[:, c] for columns c, as one matrix product per distinct k.
    Returns the column order used (sorted by k) and y in that order."""
    order = np.argsort(k.astype(np.uint8) if mats.shape[0] <= 256 else k, kind="stable")
    counts = np.bincount(k, minlength=mats.shape[0])
    xs = x[:, order]
    ys = np.empty((mats.shape[1], len(k)))
    s = 0
    for kv in np.flatnonzero(counts):
        e = s + int(counts[kv])
        np.matmul(mats[kv], xs[:, s:e], out=ys[:, s:e])
        s = e
    return order, ys


def predict_lm(lm: np.ndarray, known_k: np.ndarray, tables: Tables, inert: np.ndarray) -> np.ndarray:
    """Predict step on a level-major belief [D, L, p, R] with known capability [D, p, R] (ints)."""
    dv = derived(tables)
    D, L, p, R = lm.shape
    M = p * R
    b = lm.reshape(D, L, M)
    k = np.minimum(known_k, tables.kmax).reshape(D, M)
    p_nb = _neighbour_burning_lm(lm[FIRE, 0]).reshape(M)
    q_nb = 1.0 - p_nb
    out = np.empty((D, L, M))

    # Fire: (1 - P(nb)) T[k, 0]^T b + P(nb) T[k, 1]^T b; k = 0 for every row first, then the rows with k > 0.
    bf = b[FIRE]
    y = dv.fire2[0] @ bf
    np.multiply(y[:L], q_nb, out=out[FIRE])
    y[L:] *= p_nb
    out[FIRE] += y[L:]
    rows = np.flatnonzero(k[FIRE])
    if rows.size:
        order, y = _grouped_matmul(dv.fire2, k[FIRE, rows], bf[:, rows])
        rows = rows[order]
        fix = y[:L] * q_nb[rows]
        y[L:] *= p_nb[rows]
        fix += y[L:]
        out[FIRE][:, rows] = fix

    # Rescue: sum_f b_fire(f) T_rescue[k, f]^T b_rescue.
    if D > 1:
        br = b[RESCUE]
        if dv.rescue0_identity:
            out[RESCUE] = br
        elif dv.rescue0_const:
            np.matmul(dv.rescue0_t, br, out=out[RESCUE])
        else:
            y = (dv.rescue2[0] @ br).reshape(L, L, M)
            out[RESCUE] = np.einsum("fm,flm->lm", bf, y)
        rows = np.flatnonzero(k[RESCUE])
        if rows.size:
            order, y = _grouped_matmul(dv.rescue2, k[RESCUE, rows], br[:, rows])
            rows = rows[order]
            out[RESCUE][:, rows] = np.einsum("fm,flm->lm", bf[:, rows], y.reshape(L, L, len(rows)))

    out = out.reshape(D, L, p, R)
    if inert.any():
        out[:, :, inert] = lm[:, :, inert]
    return out


def predict(belief: np.ndarray, known_k: np.ndarray, tables: Tables, inert: np.ndarray) -> np.ndarray:
    """belief [..., p, D, L], known_k [..., p, D] int; inert [p] bool houses predicted unchanged."""
    p, D, L = belief.shape[-3:]
    lm = to_lm(np.asarray(belief, dtype=np.float64))
    kk = np.ascontiguousarray(np.asarray(known_k).reshape(-1, p, D).transpose(2, 1, 0))
    return from_lm(predict_lm(lm, kk, tables, np.asarray(inert, dtype=bool)), belief.shape[:-3])


def add_uniform_prior(bbar: np.ndarray, u: np.ndarray) -> np.ndarray:
    """(bbar + u) / (1 + L u); u broadcasts over the leading axes (shape [..., 1, 1, 1])."""
    L = bbar.shape[-1]
    return (bbar + u) / (1.0 + L * u)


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
    """[B, i, j]: the column of a level-major [.., p, B*n] array for receiver i's row at sender j's house."""
    B, n = assign.shape
    R = B * n
    return assign[:, None, :] * R + (np.arange(R).reshape(B, n, 1))


def known_capability_lm(cols: np.ndarray, known: np.ndarray, caps: np.ndarray, houses: int) -> np.ndarray:
    """[D, p, B*n]: the capability receiver i knows is at each house (its own and its heard senders')."""
    B, n, _ = cols.shape
    D = caps.shape[-1]
    c = cols.reshape(-1)
    w = known[..., None] * caps[:, None, :, :]  # [B, i, j, D]
    out = np.empty((D, houses, B * n), dtype=np.int64)
    for d in range(D):
        out[d].reshape(-1)[:] = np.bincount(c, weights=w[..., d].reshape(-1), minlength=houses * B * n)
    return out


Likelihood = Callable[[int], np.ndarray]


def update_lm(lm: np.ndarray, assign: np.ndarray, caps: np.ndarray, u: np.ndarray, known: np.ndarray,
              lik: Likelihood, tables: Tables, inert: np.ndarray) -> np.ndarray:
    """Eq. 2 on a level-major belief [D, L, p, B*n]. `lik(j)` -> [D, L, B*n] is what sender j's
    report (j = i: the own observation) says about the levels at j's house, 1 where i did not hear j.
    Returns the new level-major belief."""
    D, L, p, R = lm.shape
    B, n = assign.shape
    cols = link_columns(assign, p)
    known_k = known_capability_lm(cols, known, caps, p)
    post = predict_lm(lm, known_k, tables, inert)
    u_r = u.reshape(R)
    if (u_r != 0).any():
        post += u_r
        post /= 1.0 + L * u_r
    post2 = post.reshape(D * L, p * R)
    for j in range(n):
        c = cols[:, :, j].reshape(R)
        v = np.take(post2, c, axis=1)
        v *= lik(j).reshape(D * L, R)
        post2[:, c] = v
    z = post.sum(1)  # [D, p, R]
    ok = z > TINY
    if ok.all():
        post /= z[:, None]
        return post
    np.divide(post, z[:, None], out=post, where=ok[:, None])
    _fallbacks(post, lm, known_k, u_r, cols, lik, tables, inert, ~ok)
    return post


def _fallbacks(post, lm, known_k, u_r, cols, lik, tables, inert, bad) -> None:
    """Rare: the evidence ruled out every level the prediction allowed (possible with u = 0).
    Redo those rows with the prediction and the full likelihood product, and apply_evidence's rules."""
    D, L, p, R = lm.shape
    dd, hh, rr = np.nonzero(bad)
    agents, inv = np.unique(rr, return_inverse=True)
    bbar = predict_lm(lm[..., agents], known_k[..., agents], tables, inert)  # [D, L, p, A]
    bbar = bbar[dd, :, hh, inv]  # [m, L]
    bbar = add_uniform_prior(bbar, u_r[rr, None])
    factor = np.ones((len(rr), L))
    n = cols.shape[-1]
    for j in range(n):
        here = cols.reshape(R, n)[rr, j] == hh * R + rr
        if here.any():
            lj = lik(j)  # [D, L, R]
            factor[here] *= lj[dd[here], :, rr[here]]
    post[dd, :, hh, rr] = apply_evidence(bbar, factor)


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
) -> np.ndarray:
    """One Eq. 2 update for every agent of every episode.

    belief [B,n,p,D,L]; assign [B,n] houses; caps [B,n,D] fire/rescue capability;
    sensing [B,n]; u [B,n]; own_obs [B,n,D]; heard [B,i,j] True if receiver i got
    sender j's message; heard_obs [B,i,j,D] the observation it carried;
    sender_rel, sender_corrupt [B,n] the sender's P(intact), P(corrupted).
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
    lik_lm = np.ascontiguousarray(lik.transpose(2, 3, 4, 0, 1)).reshape(n, D, L, B * n)  # [j, D, L, B*n]
    post = update_lm(to_lm(belief), np.asarray(assign), caps, np.asarray(u, dtype=float), known,
                     lambda j: lik_lm[j], tables, np.asarray(inert, dtype=bool))
    return from_lm(post, (B, n))
