"""The compiled belief update (core/model/kernels.py) equals the numpy reference (core/model/beliefs.py) to 1e-10,
and HTLAB_KERNELS=numpy selects the reference. Each path against the loop reference, and the properties
every update keeps, are tests/core/test_beliefs.py's, parametrised over the path."""

from __future__ import annotations

import os

import numpy as np
import pytest
from core_strategies import scenarios, teams
from hypothesis import given, settings
from hypothesis import strategies as st
from test_beliefs import batched, inert_of, on_path, random_inputs

from core.model import beliefs, env, kernels, rng
from core.spec import presets


def _with(path: str, f, *a):
    """f(*a) on the given path (test_beliefs.on_path)."""
    with on_path(path):
        return f(*a)


def test_numba_is_there_and_the_env_var_selects_the_path(monkeypatch):
    assert kernels.HAVE_NUMBA  # a dependency (pyproject.toml): the kernel must not silently be skipped
    monkeypatch.delenv(kernels.ENV, raising=False)
    assert kernels.enabled() and kernels.dispatch_ok()
    assert not kernels.dispatch_ok(some_future_option=1)  # an option it does not know: the numpy path
    monkeypatch.setenv(kernels.ENV, "numpy")
    assert not kernels.enabled() and not kernels.dispatch_ok()


@settings(max_examples=60, deadline=None)
@given(s=scenarios(), n=st.integers(1, 4), seed=st.integers(0, 2**32 - 1), sharp=st.booleans())
def test_kernel_equals_numpy_on_random_inputs(s, n, seed, sharp):
    r = np.random.default_rng(seed)
    inp, t = random_inputs(r, s, 3, n, sharp)
    inert = inert_of(s)
    ref = _with("numpy", batched, inp, t, inert)
    out = _with("kernel", batched, inp, t, inert)
    assert out.shape == ref.shape
    np.testing.assert_allclose(out, ref, rtol=0, atol=1e-10)


def test_kernel_takes_the_fallbacks_as_numpy_does():
    """u = 0 and reports that rule out every level the prediction allows, or contradict each other."""
    s = presets.DISASTER_RELIEF
    r = np.random.default_rng(7)
    inp, t = random_inputs(r, s, 64, 4, sharp=True)
    inp["u"][:] = 0.0
    inp["heard"][:] = True
    inp["assign"][:] = 0  # every report about one house
    inert = inert_of(s)
    ref = _with("numpy", batched, inp, t, inert)
    out = _with("kernel", batched, inp, t, inert)
    np.testing.assert_allclose(out, ref, rtol=0, atol=1e-10)
    np.testing.assert_allclose(out.sum(-1), 1.0, atol=1e-9)


def _episode(scenario, team, path: str, B: int = 16, seed: int = 3):
    params = env.make_params(scenario, team, B)
    state = env.reset(rng.seed_keys(seed, np.arange(B)), params)
    out = []
    for t in range(scenario.horizon):
        u = rng.uniform(rng.derive(state.keys, 99, t), 0, (params.n,))
        actions = np.minimum((u * scenario.houses).astype(np.int64), scenario.houses - 1)
        state, info = _with(path, env.step, state, actions, params)
        out.append((state.levels.copy(), state.belief.copy(), info.belief_reward.copy()))
    return out


@settings(max_examples=8, deadline=None)
@given(s=scenarios(max_houses=5, max_levels=5), team=teams(max_agents=4))
def test_whole_episodes_of_the_env_agree(s, team):
    """env.step on either path: the same true states (they never read beliefs) and beliefs within 1e-10."""
    for (lv_k, b_k, _), (lv_n, b_n, _) in zip(_episode(s, team, "kernel"), _episode(s, team, "numpy"), strict=True):
        np.testing.assert_array_equal(lv_k, lv_n)
        np.testing.assert_allclose(b_k, b_n, rtol=0, atol=1e-10)


@pytest.mark.parametrize("name", ["disaster-relief", "disaster-relief-aux", "firefighting-classic"])
def test_preset_episodes_agree(name):
    p = presets.get_preset(name)
    for (lv_k, b_k, r_k), (lv_n, b_n, r_n) in zip(_episode(p.scenario, p.team, "kernel", B=64),
                                                  _episode(p.scenario, p.team, "numpy", B=64), strict=True):
        np.testing.assert_array_equal(lv_k, lv_n)
        np.testing.assert_allclose(b_k, b_n, rtol=0, atol=1e-10)
        np.testing.assert_allclose(r_k, r_n, rtol=0, atol=1e-12)


def test_update_lm_direct_call_equals_numpy():
    """kernels.update_lm itself (not through the dispatch) against beliefs.update_lm forced to numpy."""
    s = presets.DISASTER_RELIEF_AUX
    r = np.random.default_rng(11)
    inp, t = random_inputs(r, s, 5, 3)
    B, n = inp["assign"].shape
    known = inp["heard"] | np.eye(n, dtype=bool)
    lik_pairs = r.random((B * n * n, s.demands, s.levels))

    def lik(pairs):
        return lik_pairs[pairs].transpose(1, 2, 0)

    lm = beliefs.to_lm(inp["belief"])
    args = (lm, inp["assign"], inp["caps"], inp["u"], known, lik, t, inert_of(s))
    ref = _with("numpy", beliefs.update_lm, *args)
    out = kernels.update_lm(*args[:7], beliefs.derived(t), args[7])
    np.testing.assert_allclose(out, ref, rtol=0, atol=1e-10)


@pytest.mark.parametrize("path", ["kernel", "numpy"])
def test_stacked_adam_follows_torch_adam(path):
    """qnet.StackedAdam is torch's Adam (defaults, no weight decay) up to float32 rounding, on either path,
    and the same update whether a block of parameters is alone or inside a larger tensor."""
    import torch

    from core.learning.qnet import StackedAdam

    gen = torch.Generator().manual_seed(0)
    p0 = torch.randn(6, 33, 7, generator=gen)
    grads = [torch.randn(6, 33, 7, generator=gen) for _ in range(40)]
    ref = p0.clone().requires_grad_()
    opt_ref = torch.optim.Adam([ref], lr=1e-2, foreach=True)
    mine, part = p0.clone().requires_grad_(), p0[2:3].clone().requires_grad_()
    opt, opt_part = StackedAdam([mine], lr=1e-2), StackedAdam([part], lr=1e-2)

    def steps():
        for g in grads:
            for p, o, gg in ((ref, opt_ref, g), (mine, opt, g), (part, opt_part, g[2:3])):
                p.grad = gg.clone()
                o.step()

    _with(path, steps)
    torch.testing.assert_close(mine, ref, rtol=1e-5, atol=1e-6)
    assert torch.equal(mine[2:3], part)  # the block's update does not depend on its neighbours
    assert float(opt.state[mine]["step"]) == 40.0


def test_threads_compiling_at_once_jit_each_function_once():
    """Two envs stepped in threads (htlab bench --threads 2) both reach the first compile."""
    import subprocess
    import sys

    code = ("import threading\nfrom core.model import kernels\nerrs = []\n"
            "def go():\n    try:\n        kernels._compile()\n    except Exception as e:\n        errs.append(e)\n"
            "ts = [threading.Thread(target=go) for _ in range(4)]\n[t.start() for t in ts]\n[t.join() for t in ts]\n"
            "kernels._compile()\nprint(kernels._ready, errs)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                         cwd=os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
    assert out.returncode == 0 and out.stdout.strip() == "True []", out.stdout + out.stderr
