"""What a Q-network reads and how a team's networks are queried: the agent's own belief and, optionally,
inputs it knows itself (the houses its teammates' message headers put them at, a clock), grouped by
network ([G = K*n, E, F]); `q_values` gives every agent's Q on its own inputs. Never another agent's
belief, network or memory."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import torch

from core.learning.qnet import StackedMLP
from core.model import env

if TYPE_CHECKING:  # config imports this module (for INPUTS)
    from core.learning.config import LearnerParams
    from core.spec.specs import ScenarioSpec

INPUTS = ("heard", "clock")  # optional network inputs besides the belief, in this order


def extra_inputs(state: env.EnvState, houses: int, inputs: tuple[str, ...], horizon: int) -> np.ndarray | None:
    """[B, n, F] the optional inputs of every agent, from what it knows itself (None if none asked):

    - "heard": for each teammate j != i in team order, the one-hot house that j's message header
      put it at in the last step, zeros if i did not receive j's message (or before the first step):
      (n - 1) * p numbers. A lost message tells nothing; a corrupted one keeps its header.
    - "clock": the one-hot step t about to be taken, 0..horizon-1 (later steps read as the last)."""
    parts = []
    B, n = state.belief.shape[:2]
    for name in inputs:
        if name == "heard":
            x = np.zeros((B, n, n, houses))
            if state.actions is not None:
                hot = np.eye(houses)[state.actions]  # [B, j, p]
                x = state.heard[..., None] * hot[:, None, :, :]  # [B, i, j, p]
            others = np.array([[j for j in range(n) if j != i] for i in range(n)], dtype=np.int64).reshape(n, n - 1)
            parts.append(x[:, np.arange(n)[:, None], others].reshape(B, n, -1))
        elif name == "clock":
            x = np.zeros((B, n, horizon))
            x[..., min(state.t, horizon - 1)] = 1.0
            parts.append(x)
        else:
            raise ValueError(f"inputs: unknown {name!r}; known: {', '.join(INPUTS)}")
    return np.concatenate(parts, axis=-1) if parts else None


def observation_vector(x: np.ndarray | env.EnvState, inputs: tuple[str, ...] = (), horizon: int | None = None,
                       houses: int | None = None) -> np.ndarray:
    """The Q-network input [B, n, F]: the agent's belief flattened per agent (p*D*L numbers), then the
    optional `inputs` (extra_inputs; they need the EnvState, and its horizon and houses)."""
    belief = x.belief if isinstance(x, env.EnvState) else x
    flat = belief.reshape(belief.shape[:2] + (-1,))
    if not inputs:
        return flat
    if not isinstance(x, env.EnvState):
        raise ValueError(f"inputs {list(inputs)}: need the EnvState, not only the belief")
    if "clock" in inputs and horizon is None:
        raise ValueError("inputs: the clock needs the horizon")
    return np.concatenate([flat, extra_inputs(x, houses or belief.shape[2], inputs, horizon or 1)], axis=-1)


# Layout: the env batch is run-major [B = K*E, n, ...]; the networks are [G = K*n, E, ...].
def to_groups(x: np.ndarray, K: int, n: int) -> np.ndarray:
    E = x.shape[0] // K
    return x.reshape((K, E, n) + x.shape[2:]).swapaxes(1, 2).reshape((K * n, E) + x.shape[2:])


def from_groups(x: np.ndarray, K: int, n: int) -> np.ndarray:
    E = x.shape[1]
    return x.reshape((K, n, E) + x.shape[2:]).swapaxes(1, 2).reshape((K * E, n) + x.shape[2:])


def grouped_inputs(belief: np.ndarray, K: int, n: int, extra: np.ndarray | None = None) -> torch.Tensor:
    """[G = K*n, E, F] float32 network inputs: every agent's own belief (then its extra inputs,
    [B, n, F'], if any), grouped by network, in one copy (layout change and float32 together)."""
    B = belief.shape[0]
    E = B // K
    flat = belief.reshape(B, n, -1)
    if extra is not None:
        flat = np.concatenate([flat, extra], axis=-1)
    x = flat.reshape(K, E, n, -1).transpose(0, 2, 1, 3)
    out = np.empty(x.shape, dtype=np.float32)
    np.copyto(out, x, casting="same_kind")
    return torch.from_numpy(out.reshape(K * n, E, -1))


def make_net(lp: LearnerParams, scenario: ScenarioSpec, n: int, groups: int,
             generators: list[torch.Generator] | None = None) -> StackedMLP:
    """Q-networks for `groups` agents; they remember which inputs they read (state_inputs)."""
    net = StackedMLP(groups, [lp.input_dim(scenario, n), *lp.hidden, scenario.houses], generators)
    net.inputs, net.horizon = lp.inputs, scenario.horizon
    return net


def state_inputs(state: env.EnvState, K: int, n: int, inputs: tuple[str, ...], horizon: int) -> torch.Tensor:
    """The grouped inputs of every agent in `state`: its belief and the optional inputs it knows."""
    houses = state.belief.shape[2]
    extra = extra_inputs(state, houses, inputs, horizon) if inputs else None
    return grouped_inputs(state.belief, K, n, extra)


def q_values(net: StackedMLP, x: np.ndarray | env.EnvState, K: int, n: int,
             inputs: torch.Tensor | None = None) -> np.ndarray:
    """[B, n, p] Q-values of every agent's own network on its own inputs. `x` is the belief
    [B, n, p, D, L], or the EnvState (needed when the network reads more than the belief)."""
    if inputs is None:
        extra = getattr(net, "inputs", ())
        if isinstance(x, env.EnvState):
            inputs = state_inputs(x, K, n, extra, getattr(net, "horizon", 1))
        elif extra:
            raise ValueError(f"q_values: this network also reads {list(extra)}: pass the EnvState, not the belief")
        else:
            inputs = grouped_inputs(x, K, n)
    with torch.no_grad():
        q = net(inputs)
    return from_groups(q.numpy(), K, n)
