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


class StackedAdam:
    """Adam (torch.optim.Adam's algorithm and defaults, no weight decay) over stacked parameters, each
    parameter tensor updated in one compiled pass (core/kernels.adam) instead of torch's ~8 foreach kernels,
    each a pass over memory (docs/performance.md: Adam was a third of a stacked round). The update of an
    element never depends on its neighbours, so a network's update is the same alone or stacked.
    HTLAB_KERNELS=numpy (or no numba): the same formula with torch's in-place ops, in torch's foreach order.

    `state[p]` holds "step" (a 0-d float tensor), "exp_avg" and "exp_avg_sq", as torch's Adam does, so
    checkpoints keep their format."""

    def __init__(self, params, lr: float, betas: tuple[float, float] = (0.9, 0.999), eps: float = 1e-8):
        self.params = list(params)
        self.lr, self.betas, self.eps = lr, betas, eps
        self.state: dict[torch.Tensor, dict[str, torch.Tensor]] = {}

    def zero_grad(self, set_to_none: bool = True) -> None:
        for p in self.params:
            p.grad = None

    def _state(self, p: torch.Tensor) -> dict[str, torch.Tensor]:
        st = self.state.get(p)
        if st is None:
            st = self.state[p] = {"step": torch.tensor(0.0), "exp_avg": torch.zeros_like(p),
                                  "exp_avg_sq": torch.zeros_like(p)}
        return st

    @torch.no_grad()
    def step(self) -> None:
        from core.model import kernels

        b1, b2 = self.betas
        compiled = kernels.enabled()
        for p in self.params:
            if p.grad is None:
                continue
            st = self._state(p)
            st["step"] += 1.0
            t = float(st["step"])
            g, m, v = p.grad, st["exp_avg"], st["exp_avg_sq"]
            if compiled and p.is_contiguous() and m.is_contiguous() and v.is_contiguous():
                flat = lambda x: x.detach().contiguous().view(-1).numpy()  # noqa: E731 - views, no copy
                kernels.adam(flat(p), flat(g), flat(m), flat(v), self.lr, b1, b2, self.eps, t)
                continue
            m.lerp_(g, 1 - b1)
            v.mul_(b2).addcmul_(g, g, value=1 - b2)
            denom = (v.sqrt() / (1 - b2**t) ** 0.5).add_(self.eps)
            p.addcdiv_(m, denom, value=-(self.lr / (1 - b1**t)))
