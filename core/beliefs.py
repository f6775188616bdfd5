"""Batched belief update, Eq. 2, for B episodes x n agents x p houses x D demands.

An agent's belief is factored: one distribution over the L levels per house
and demand (docs/model.md, "Belief"). The update is

    predict   bbar = sum_l b(l) T(l -> l' | capability the agent knows of, context)
    prior     bbar = (bbar + u) / (1 + L u)
    evidence  b'  ∝ bbar * O(own z | l') * prod_j I(message_j | l')

with the fire context "a neighbour burns" and the rescue context "fire level
of the same house" taken from the agent's own belief, and houses it has no
news of predicted without the capability it did not hear about.
"""

from __future__ import annotations

import numpy as np

from .tables import FIRE, RESCUE, Tables

TINY = 1e-300


def neighbour_burning_prob(p_zero: np.ndarray) -> np.ndarray:
    """P(at least one line neighbour burns) from P(fire = 0) per house, last axis houses."""
    ones = np.ones(p_zero.shape[:-1] + (1,))
    left = np.concatenate([ones, p_zero[..., :-1]], axis=-1)
    right = np.concatenate([p_zero[..., 1:], ones], axis=-1)
    return 1.0 - left * right


def predict(belief: np.ndarray, known_k: np.ndarray, tables: Tables, inert: np.ndarray) -> np.ndarray:
    """belief [..., p, D, L], known_k [..., p, D] int; inert [p] bool houses predicted unchanged."""
    b_fire = belief[..., FIRE, :]
    k = np.minimum(known_k, tables.kmax)
    p_nb = neighbour_burning_prob(b_fire[..., 0])[..., None, None]
    Tf = tables.fire[k[..., FIRE]]  # [..., p, 2, L, L]
    mix = p_nb * Tf[..., 1, :, :] + (1.0 - p_nb) * Tf[..., 0, :, :]
    out = np.empty_like(belief)
    out[..., FIRE, :] = np.einsum("...l,...lm->...m", b_fire, mix)
    if belief.shape[-2] > 1:
        Tr = tables.rescue[k[..., RESCUE]]  # [..., p, F, L, L]
        mix_r = np.einsum("...f,...flm->...lm", b_fire, Tr)
        out[..., RESCUE, :] = np.einsum("...l,...lm->...m", belief[..., RESCUE, :], mix_r)
    if inert.any():
        out[..., inert, :, :] = belief[..., inert, :, :]
    return out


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
    onehot = assign[..., None] == np.arange(p)  # [B,j,p]
    eye = np.eye(n, dtype=bool)
    known = heard | eye  # own assignment is always known
    contrib = onehot[..., None] * caps[:, :, None, :]  # [B,j,p,D]
    known_k = np.einsum("bij,bjpd->bipd", known.astype(np.int64), contrib)
    bbar = predict(belief, known_k, tables, inert)
    bbar = add_uniform_prior(bbar, u[:, :, None, None, None])

    # Likelihood each sender j contributes to receiver i, over the levels of j's house.
    d_idx = np.arange(D)
    z = np.where(eye[None, :, :, None], own_obs[:, None, :, :], heard_obs)  # [B,i,j,D]
    sens_j = np.broadcast_to(sensing[:, None, :, None], z.shape)
    obs_rows = tables.obs[d_idx, sens_j, :, z]  # [B,i,j,D,L]
    rel = np.where(eye[None], 1.0, sender_rel[:, None, :])[..., None, None]
    cor = np.where(eye[None], 0.0, sender_corrupt[:, None, :])[..., None, None]
    lik = message_likelihood(obs_rows, rel, cor, tables.n_obs)
    lik = np.where(known[..., None, None], lik, 1.0)
    at = onehot[:, None, :, :, None, None]  # [B,1,j,p,1,1]
    factor = np.where(at, lik[:, :, :, None, :, :], 1.0).prod(axis=2)  # [B,i,p,D,L]
    return apply_evidence(bbar, factor)
