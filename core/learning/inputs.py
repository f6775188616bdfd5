"""What a Q-network reads: the agent's own belief and, optionally, inputs it knows itself (the houses its
teammates' message headers put them at, a clock). Never another agent's belief, network or memory."""

from __future__ import annotations

import numpy as np

from core.model import env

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
