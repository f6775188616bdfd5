"""Every agent's own replay memory, stored stacked: one ring buffer row per transition, so a minibatch
of every network is one gather.

A row is [obs (F), next obs (F), action, reward, cont, extra (X)]: cont multiplies the discounted
bootstrap, 1 for a one-step transition, γ^(m-1) for an m-step one (its reward the m rewards' discounted
sum, next obs m steps on), 0 where the target must not bootstrap (a finite horizon's last step); the
action is stored as a float (exact: houses < 2^24);
`extra` holds what an algorithm records beside the transition (the guided learner: the potential's
values of every house at the true state, X = p). Network g only ever samples its own rows."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from core.model import rng


@dataclass(frozen=True)
class Batch:
    """One minibatch per network, [G, bs, ...]."""

    obs: torch.Tensor
    nxt: torch.Tensor
    act: torch.Tensor  # int64
    rew: torch.Tensor
    cont: torch.Tensor
    extra: torch.Tensor | None


class ReplayMemory:
    def __init__(self, groups: int, capacity: int, obs_dim: int, extra: int = 0):
        self.G, self.M, self.F, self.X = groups, capacity, obs_dim, extra
        F = obs_dim
        self.buf = torch.zeros(groups, capacity, 2 * F + 3 + extra)
        self.A, self.R, self.C = 2 * F, 2 * F + 1, 2 * F + 2
        self.buf[..., self.C] = 1.0
        self.obs, self.nxt = self.buf[..., :F], self.buf[..., F:2 * F]  # views
        self.rew, self.cont = self.buf[..., self.R], self.buf[..., self.C]
        self.extra = self.buf[..., 2 * F + 3:] if extra else None
        self.ptr = 0
        self.size = 0
        self._offset = torch.arange(groups)[:, None] * capacity  # row of network g's memory in the flat buffer

    @property
    def act(self) -> torch.Tensor:
        """[G, M] int64 actions (a copy)."""
        return self.buf[..., self.A].long()

    def store(self, x: torch.Tensor, act: np.ndarray, rew: np.ndarray, x_next: torch.Tensor, cont: float,
              extra: np.ndarray | None = None) -> None:
        """Append E transitions to every network's memory: x, x_next [G, E, F]; act, rew [G, E];
        extra [G, E, X] when the memory keeps extras."""
        G, E = x.shape[:2]
        tail = np.empty((G, E, 3 + self.X), dtype=np.float32)
        tail[..., 0], tail[..., 1], tail[..., 2] = act, rew, cont
        if self.X:
            tail[..., 3:] = extra
        rows = torch.cat([x, x_next, torch.from_numpy(tail)], dim=-1)  # [G, E, row]
        start, done = self.ptr, 0
        while done < E:  # contiguous slices of the ring buffer (two when it wraps)
            m = min(E - done, self.M - start)
            self.buf[:, start:start + m] = rows[:, done:done + m]
            done += m
            start = (start + m) % self.M
        self.ptr = (self.ptr + E) % self.M
        self.size = min(self.size + E, self.M)

    def indices(self, keys: np.ndarray, counter: int, bs: int) -> np.ndarray:
        """[G, bs] the rows network g samples for update `counter`, uniform over its filled memory."""
        u = rng.uniform(rng.derive(keys, counter), 0, (bs,))
        return np.minimum((u * self.size).astype(np.int64), self.size - 1)

    def sample(self, keys: np.ndarray, counter: int, bs: int) -> Batch:
        idx = torch.from_numpy(self.indices(keys, counter, bs))
        flat = (idx + self._offset).view(-1)
        rows = self.buf.view(-1, self.buf.shape[-1]).index_select(0, flat).view(self.G, bs, -1)  # one gather
        F = self.F
        # contiguous copies: bmm's backward on a strided input takes a slow path (3x at 16 networks)
        return Batch(rows[..., :F].contiguous(), rows[..., F:2 * F].contiguous(), rows[..., self.A].long(),
                     rows[..., self.R], rows[..., self.C], rows[..., 2 * F + 3:] if self.X else None)

    def state(self, sl: slice) -> dict:
        """The rows of networks `sl`, for a checkpoint (the format of every earlier checkpoint, plus
        "extra" when kept)."""
        n = self.size
        out = {"obs": self.obs[sl, :n].clone(), "next": self.nxt[sl, :n].clone(),
               "act": self.buf[sl, :n, self.A].long(), "rew": self.rew[sl, :n].clone(),
               "cont": self.cont[sl, :n].clone(), "ptr": self.ptr, "size": n}
        if self.X:
            out["extra"] = self.extra[sl, :n].clone()
        return out

    def load(self, sl: slice, b: dict) -> None:
        n = b["size"]
        self.obs[sl, :n], self.nxt[sl, :n] = b["obs"], b["next"]
        self.buf[sl, :n, self.A], self.rew[sl, :n] = b["act"].to(self.buf.dtype), b["rew"]
        if "cont" in b:  # checkpoints written before the finite horizon always bootstrapped
            self.cont[sl, :n] = b["cont"]
        if self.X:
            if "extra" not in b:
                raise ValueError("resume: this learner keeps extras beside each transition; the checkpoint has none")
            self.extra[sl, :n] = b["extra"]
        self.ptr, self.size = b["ptr"], n
