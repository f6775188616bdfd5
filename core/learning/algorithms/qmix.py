"""QMIX (Rashid et al. 2018): centralised training through a monotonic mixer, decentralised execution.

Each agent keeps its own Q-network on its own belief and its own inputs and acts alone on it, as in
every learner. In training only, each run has a mixing network that combines the Q-values of the houses
its agents went to into one team value

    Q_tot(s, q) = w2(s) · elu(q W1(s) + b1(s)) + V(s),      W1, w2 >= 0 (absolute values)

whose weights are outputs of hypernetworks on the TRUE state s (one-hot levels of every house and the
step: `state_features`), which no agent ever reads. Q_tot is monotonic in every agent's Q, so each agent's
own argmax is the argmax of Q_tot: the greedy joint policy the mixer trains is the decentralised one.
The loss, per run, is the TD error of Q_tot against the mean of the agents' training rewards (as VDN:
b_th and w shape it) plus the discounted target mixer on the target networks' maxima at the next state:

    y = mean_i r_i + γ cont · Q_tot'(s', (max_a' Q'_i(x'_i, a'))_i)

The agents of a run sample the same joint transitions (their memories are in lockstep; they share the
first agent's key) and every transition keeps s and s' beside it (`extras`, `next_extras`). One mixer and
one target mixer per run, stacked [K, ...] like the agents' networks (core.learning.qnet): the loss is a
sum of per-run terms and Adam is elementwise, so a run trains exactly as it would alone. Hypernetworks:
W1, b1 and w2 one linear layer each (one stacked layer for the three), V two layers; width `mixer_embed`.
Not the paper's learner."""

from __future__ import annotations

import numpy as np
import torch

from core.learning.memory import Batch
from core.learning.qnet import StackedAdam, StackedMLP
from core.learning.trainer import Trainer
from core.model import env, rng

S_MIXER = 7004  # the mixers' initial weights


def state_features(state: env.EnvState, levels: int, horizon: int) -> np.ndarray:
    """[B, S] the mixer's state: every house's and demand's true level one-hot (p × D × L), then the step
    about to be taken one-hot (h; later steps read as the last). S = p·D·L + h."""
    B = state.levels.shape[0]
    hot = np.zeros(state.levels.shape + (levels,))
    np.put_along_axis(hot, state.levels[..., None], 1.0, axis=-1)
    clock = np.zeros((B, horizon))
    clock[:, min(state.t, horizon - 1)] = 1.0
    return np.concatenate([hot.reshape(B, -1), clock], axis=1)


class Mixer(torch.nn.Module):
    """K monotonic mixers, one per run, stacked: q [K, bs, n] and s [K, bs, S] -> Q_tot [K, bs]."""

    def __init__(self, runs: int, n: int, state_dim: int, embed: int, generators: list[torch.Generator] | None):
        super().__init__()
        self.n, self.embed = n, embed
        self.hyper = StackedMLP(runs, [state_dim, n * embed + 2 * embed], generators)  # W1 | b1 | w2
        self.value = StackedMLP(runs, [state_dim, embed, 1], generators)  # V(s)

    def forward(self, q: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
        K, bs, n = q.shape
        e = self.embed
        h = self.hyper(s)
        w1 = h[..., :n * e].abs().view(K, bs, n, e)
        b1, w2 = h[..., n * e:n * e + e], h[..., n * e + e:].abs()
        hidden = torch.nn.functional.elu(torch.einsum("kbn,kbne->kbe", q, w1) + b1)
        return (hidden * w2).sum(-1) + self.value(s).squeeze(-1)


class QMIX(Trainer):
    algorithm = "qmix"

    def __init__(self, configs):
        sc = configs[0].scenario
        self.state_dim = sc.houses * sc.demands * sc.levels + sc.horizon
        # s, then s' (before the memory is made), after the columns a subclass keeps first (guided_qmix.py)
        self.state_at = getattr(self, "extra_width", 0)
        self.extra_width = self.state_at + 2 * self.state_dim
        super().__init__(configs)
        self.sample_keys = np.repeat(self.net_keys[::self.n], self.n)  # joint minibatches per run
        gens = [torch.Generator().manual_seed(int(rng.derive(rng.seed_keys(c.seed, 1)[0], S_MIXER)))
                for c in self.configs]
        self.mixer = Mixer(self.K, self.n, self.state_dim, self.lp.mixer_embed, gens)
        self.target_mixer = Mixer(self.K, self.n, self.state_dim, self.lp.mixer_embed, None)
        self.target_mixer.load_state_dict(self.mixer.state_dict())
        self.opt = StackedAdam([*self.online.parameters(), *self.mixer.parameters()], lr=self.lp.lr)

    def _features(self, state: env.EnvState) -> np.ndarray:
        s = state_features(state, self.scenario.levels, self.scenario.horizon)
        return np.broadcast_to(s[:, None], (len(s), self.n, self.state_dim))

    def extras(self, state: env.EnvState, t: int) -> np.ndarray:
        return self._features(state)

    def next_extras(self, state: env.EnvState) -> np.ndarray:
        return self._features(state)

    def loss(self, batch: Batch) -> torch.Tensor:
        return self.run_losses(batch).sum()  # the sum over runs keeps their gradients apart

    def run_losses(self, batch: Batch) -> torch.Tensor:
        """[K] each run's TD loss of its mixed Q_tot."""
        K, n, bs, S = self.K, self.n, batch.obs.shape[1], self.state_dim
        q_all, v_next = self.next_values(batch)
        per_run = lambda x: x.view(K, n, bs).transpose(1, 2)  # noqa: E731 - [G, bs] -> [K, bs, n]
        q = per_run(q_all.gather(-1, batch.act[..., None]).squeeze(-1))
        s = batch.extra[..., self.state_at:].reshape(K, n, bs, 2 * S)[:, 0]  # the joint sample: every row holds s, s'
        q_tot = self.mixer(q, s[..., :S])
        with torch.no_grad():
            v_tot = self.target_mixer(per_run(v_next), s[..., S:])
        cont = batch.cont.view(K, n, bs)[:, 0]
        target = batch.rew.view(K, n, bs).mean(1) + self.gamma * cont * v_tot
        return self.td_error(q_tot, target).mean(dim=1)

    def sync_target(self) -> None:
        super().sync_target()
        self.target_mixer.load_state_dict(self.mixer.state_dict())

    # checkpoints: the run's mixer, target mixer and their Adam state beside what every learner keeps
    def run_state(self, k: int) -> dict:
        st = super().run_state(k)
        sl = slice(k, k + 1)
        st["mixer"] = [p.detach()[sl].clone() for p in self.mixer.parameters()]
        st["target_mixer"] = [p.detach()[sl].clone() for p in self.target_mixer.parameters()]
        st["mixer_adam"] = self.adam_state(self.mixer.parameters(), sl)
        return st

    def load_run_state(self, k: int, st: dict) -> None:
        if "mixer" not in st:
            raise ValueError("resume: a qmix run's checkpoint keeps its mixer; this one has none")
        super().load_run_state(k, st)
        sl = slice(k, k + 1)
        with torch.no_grad():
            for net, key in ((self.mixer, "mixer"), (self.target_mixer, "target_mixer")):
                for p, v in zip(net.parameters(), st[key], strict=True):
                    p[sl] = v
        self.load_adam_state(self.mixer.parameters(), st["mixer_adam"], sl)
