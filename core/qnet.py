"""G independent MLP Q-networks stored stacked and run in one batched call.

G = teams x agents of a sweep. Weights are [G, fan_in, fan_out] tensors and a
layer is one `torch.baddbmm`, so G networks cost about one larger matmul; yet
each network only ever sees its own rows: the loss is a sum of per-network
terms and Adam is elementwise, so gradients and updates are exactly those of
G separately trained networks.
"""

from __future__ import annotations

import math

import torch


class StackedMLP(torch.nn.Module):
    def __init__(self, groups: int, sizes: list[int], generators: list[torch.Generator] | None = None):
        super().__init__()
        self.sizes = list(sizes)
        self.weights = torch.nn.ParameterList()
        self.biases = torch.nn.ParameterList()
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:], strict=True):
            self.weights.append(torch.nn.Parameter(torch.empty(groups, fan_in, fan_out)))
            self.biases.append(torch.nn.Parameter(torch.empty(groups, 1, fan_out)))
        self.reset_parameters(generators)
        # The layers as plain tuples: ParameterList indexing costs more than a small layer's matmul.
        # (load_state_dict and checkpoints write into these same Parameter objects.)
        self._layers = tuple(zip(self.weights, self.biases, strict=True))

    @torch.no_grad()
    def reset_parameters(self, generators: list[torch.Generator] | None = None, offset: int = 0) -> None:
        """torch.nn.Linear's default init (uniform ±1/sqrt(fan_in)), drawn per network from
        its own generator so a network's init does not depend on what is stacked beside it."""
        groups = self.weights[0].shape[0]
        for g in range(groups):
            gen = generators[g] if generators else None
            for w, b in zip(self.weights, self.biases, strict=True):
                bound = 1.0 / math.sqrt(w.shape[1])
                w[g].uniform_(-bound, bound, generator=gen)
                b[g].uniform_(-bound, bound, generator=gen)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x [G, N, in] -> [G, N, out]."""
        *hidden, (w_out, b_out) = self._layers
        for w, b in hidden:
            x = torch.relu_(torch.baddbmm(b, x, w))
        return torch.baddbmm(b_out, x, w_out)
