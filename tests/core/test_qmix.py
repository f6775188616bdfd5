"""QMIX (core/learning/algorithms/qmix.py): the mixer's state, its monotonicity (each agent's argmax is the
mixer's), the transitions' states, the loss's gradient against a loop reference that writes every run's mixer out with
plain matrices, stacked == alone with the mixers, and an exact resume; and guidance-then-QMIX
(core/learning/algorithms/guided_qmix.py) held to the same, its columns those of the two learners it joins."""

import dataclasses
import itertools

import numpy as np
import pytest
import torch

from core.evaluation.evaluate import EvalConfig, evaluate_nets
from core.learning import checkpoint
from core.learning.algorithms.guided import GuidedDQN
from core.learning.algorithms.guided_qmix import GuidedQMIX
from core.learning.algorithms.qmix import QMIX, Mixer, state_features
from core.learning.config import LearnerParams, TrainConfig, learner_from_dict
from core.learning.learner import make_trainer
from core.model import env, rng
from core.spec import presets

QMIX_SMALL = LearnerParams(algorithm="qmix", hidden=(32,), batch_size=32, buffer_size=2000, learning_starts=64,
                           num_envs=4, target_every=50, mixer_embed=8)


def cfg(seed=0, team=None, episodes=16, reward="belief", steps=6, **opts):
    sc = dataclasses.replace(presets.DISASTER_RELIEF, horizon=steps).validate()
    lp = dataclasses.replace(QMIX_SMALL, **opts)
    return TrainConfig(sc, team or presets.fig4_team(1), episodes=episodes, seed=seed, reward=reward,
                       learner=lp).validate()


def train(configs):
    return make_trainer(configs).run()


def test_the_named_learner_is_qmix_with_the_papers_settings():
    lp = learner_from_dict("qmix")
    assert lp == dataclasses.replace(LearnerParams(), algorithm="qmix") and lp.mixer_embed == 32
    assert isinstance(make_trainer([cfg()]), QMIX)


def test_state_features_are_one_hot_levels_then_the_step():
    c = cfg()
    params = env.make_params(c.scenario, c.team, 5)
    state = env.reset(rng.seed_keys(4, 5), params)
    state, _ = env.step(state, np.zeros((5, 3), dtype=np.int64), params)
    sc = c.scenario
    f = state_features(state, sc.levels, sc.horizon)
    assert f.shape == (5, sc.houses * sc.demands * sc.levels + sc.horizon)
    for b in range(5):  # loop reference
        want = []
        for house in range(sc.houses):
            for d in range(sc.demands):
                want.extend(float(lv == state.levels[b, house, d]) for lv in range(sc.levels))
        want.extend(float(t == 1) for t in range(sc.horizon))
        np.testing.assert_array_equal(f[b], want)


def test_the_mixer_is_monotonic_so_each_agents_argmax_is_the_joint_argmax():
    """Q_tot never decreases in any agent's Q, so over every joint action of random Q tables the best joint
    action is each agent's own best (IGM): the decentralised greedy policies are what the mixer trains."""
    n, p, S, e, runs = 3, 4, 11, 8, 5
    gens = [torch.Generator().manual_seed(s) for s in range(runs)]
    mixer = Mixer(runs, n, S, e, gens)
    g = torch.Generator().manual_seed(9)
    for _ in range(20):
        s = torch.rand(runs, 1, S, generator=g)
        tables = torch.randn(runs, n, p, generator=g) * 3  # every agent's Q of every house, negatives too
        joint = torch.tensor(list(itertools.product(range(p), repeat=n)))  # [p^n, n]
        q = tables[:, torch.arange(n), joint]  # [runs, p^n, n]
        q_tot = mixer(q, s.expand(runs, len(joint), S))
        for k in range(runs):
            assert tuple(joint[q_tot[k].argmax()].tolist()) == tuple(tables[k].argmax(-1).tolist())
        qq = torch.randn(runs, 16, n, generator=g, requires_grad=True)
        grad, = torch.autograd.grad(mixer(qq, torch.rand(runs, 16, S, generator=g)).sum(), qq)
        assert (grad >= 0).all() and (grad > 0).any()


@pytest.mark.parametrize("opts", [{}, {"n_step": 2, "inputs": ("clock",), "horizon": "finite"}])
def test_every_transition_keeps_its_state_and_the_state_it_reaches(opts):
    """One round without updates: a row's s is the state at its step (step t's row t), the same in every
    agent's row of the run; its s' is the state n_step steps on (the s of row t + m), the last state at the end."""
    tr = make_trainer([cfg(s, episodes=4, learning_starts=10**6, **opts) for s in (0, 1)])
    tr.run_round()
    S, E, h, m = tr.state_dim, tr.E, tr.scenario.horizon, tr.lp.n_step
    ex = tr.memory.extra[:, :tr.memory.size]  # [G, h*E, 2S]
    assert (ex.view(tr.K, tr.n, -1, 2 * S) == ex.view(tr.K, tr.n, -1, 2 * S)[:, :1]).all()
    s0 = state_features(env.reset(tr.episode_keys(0), tr.params), tr.scenario.levels, h)
    np.testing.assert_array_equal(ex[::tr.n, :E, :S].reshape(-1, S).numpy(), s0)
    for t in range(h):
        rows = ex[:, t * E:(t + 1) * E]
        assert (rows[..., S - h + t] == 1).all()  # s is at step t
        nxt = min(t + m, h)
        if nxt < h:
            assert torch.equal(rows[..., S:], ex[:, nxt * E:(nxt + 1) * E, :S])
        else:
            assert (rows[..., 2 * S - 1] == 1).all()  # the state after the last step reads as the last step


def reference_loss(tr: QMIX, idx: np.ndarray) -> torch.Tensor:
    """The QMIX loss of one minibatch written out per run and sample with plain matrices: no stacking."""
    n, S, e, total = tr.n, tr.state_dim, tr.lp.mixer_embed, torch.zeros(())
    at = tr.state_at
    mem = tr.memory

    def mix(mixer, k, q, s):
        hw, hb = mixer.hyper.weights[0][k], mixer.hyper.biases[0][k, 0]
        h = s @ hw + hb
        w1, b1, w2 = h[:n * e].abs().reshape(n, e), h[n * e:n * e + e], h[n * e + e:].abs()
        (v0, v1), (c0, c1) = mixer.value.weights, mixer.value.biases
        v = torch.relu(s @ v0[k] + c0[k, 0]) @ v1[k] + c1[k, 0]
        return torch.nn.functional.elu(q @ w1 + b1) @ w2 + v[0]

    def net(model, g, x):
        return model(x[None, None].expand(tr.G, 1, -1))[g, 0]

    for k in range(tr.K):
        bs = idx.shape[1]
        for j in range(bs):
            row = idx[k * n, j]
            qs, vs, rs = [], [], []
            for i in range(n):
                g = k * n + i
                assert idx[g, j] == row  # joint samples
                qs.append(net(tr.online, g, mem.obs[g, row])[mem.act[g, row]])
                with torch.no_grad():
                    qn = net(tr.target, g, mem.nxt[g, row])
                    best = net(tr.online, g, mem.nxt[g, row]).argmax() if tr.lp.target == "double" else qn.argmax()
                    vs.append(qn[best])
                rs.append(mem.rew[g, row])
            s, s_next = mem.extra[k * n, row, at:at + S], mem.extra[k * n, row, at + S:]
            q_tot = mix(tr.mixer, k, torch.stack(qs), s)
            with torch.no_grad():
                y = sum(rs) / n + tr.gamma * mem.cont[k * n, row] * mix(tr.target_mixer, k, torch.stack(vs), s_next)
            total = total + (q_tot - y) ** 2 / bs
    return total


def reference_guide_loss(tr: GuidedQMIX, idx: np.ndarray) -> torch.Tensor:
    """The guidance loss per network and sample: every house's Q against the potential's value of it."""
    total, m = torch.zeros(()), tr.memory
    for g in range(tr.G):
        for j in idx[g]:
            q = tr.online(m.obs[None, None, g, j].expand(tr.G, 1, -1))[g, 0]
            total = total + ((q - m.extra[g, j, :tr.p]) ** 2).mean() / len(idx[g])
    return total


GUIDED_QMIX = dict(algorithm="guided_qmix", inputs=("clock",), horizon="finite", guide_anchor=0.5)


@pytest.mark.parametrize("opts,guiding", [({}, False), ({"target": "double"}, False),
                                          ({"n_step": 2, "inputs": ("clock",), "horizon": "finite"}, False),
                                          (GUIDED_QMIX, False), (GUIDED_QMIX, True)])
def test_update_gradient_equals_loop_reference(opts, guiding):
    """guided_qmix after its guidance phase (16 of 16 episodes done): QMIX's loss plus guide_anchor times the
    guidance; in it (a run of 48 stopped at 16): the guidance alone."""
    tr = make_trainer([cfg(s, reward=r, episodes=48 if guiding else 16, **opts)
                       for s, r in ((0, "belief"), (1, "system"))])
    while tr.episodes_done < 16:
        tr.run_round()
    assert (isinstance(tr, GuidedQMIX) and tr.guiding()) is guiding
    u = rng.uniform(rng.derive(np.repeat(tr.net_keys[::tr.n], tr.n), tr.updates), 0, (tr.lp.batch_size,))
    idx = np.minimum((u * tr.memory.size).astype(np.int64), tr.memory.size - 1)
    tr.opt.step = lambda: None
    tr.update()
    params = [*tr.online.parameters(), *tr.mixer.parameters()]
    got = [None if p.grad is None else p.grad.clone() for p in params]
    assert all(g.abs().sum() > 0 for g in got[:len(list(tr.online.parameters()))])
    for p in params:
        p.grad = None
    guided = isinstance(tr, GuidedQMIX)
    if guided and tr.guiding():
        ref = reference_guide_loss(tr, idx)
    else:
        ref = reference_loss(tr, idx) + (tr.lp.guide_anchor * reference_guide_loss(tr, idx) if guided else 0)
    ref.backward()
    if guided and tr.guiding():  # the mixer has no part in the guidance
        assert all(p.grad is None for p in tr.mixer.parameters())
        params, got = params[:len(list(tr.online.parameters()))], got[:len(list(tr.online.parameters()))]
    for g, p in zip(got, params, strict=True):
        torch.testing.assert_close(g, p.grad, rtol=1e-4, atol=1e-6)


@pytest.mark.parametrize("opts", [{}, GUIDED_QMIX])
def test_stacked_runs_match_runs_trained_alone_with_their_mixers(opts):
    configs = [cfg(0, presets.fig4_team(1), **opts), cfg(1, presets.fig4_team(2, noisy=True), **opts),
               cfg(2, presets.fig4_team(0), reward="system", **opts)]
    stacked = train(configs)
    for k, c in enumerate(configs):
        alone = train([c])
        assert stacked.curves[k] == alone.curves[0]
        n = c.team.n
        for ps, pa in zip(stacked.online.parameters(), alone.online.parameters(), strict=True):
            torch.testing.assert_close(ps[k * n:(k + 1) * n], pa, rtol=1e-5, atol=1e-6)
        for net in ("mixer", "target_mixer"):
            for ps, pa in zip(getattr(stacked, net).parameters(), getattr(alone, net).parameters(), strict=True):
                torch.testing.assert_close(ps[k:k + 1], pa, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("opts", [{}, GUIDED_QMIX])
def test_resumes_exactly_with_its_mixer_and_evaluates_decentralised(tmp_path, opts):
    c = cfg(5, episodes=32, target_every=7, **opts)
    straight = train([c])
    part = make_trainer([c])
    for _ in range(4):
        part.run_round()
    checkpoint.save(part, 0, tmp_path / "run")
    resumed = checkpoint.resume([tmp_path / "run"])
    assert type(resumed) is type(straight)
    resumed.run()
    assert resumed.curves[0] == straight.curves[0]
    for net in ("online", "target", "mixer", "target_mixer"):
        for pr, ps in zip(getattr(resumed, net).parameters(), getattr(straight, net).parameters(), strict=True):
            assert torch.equal(pr, ps)
    assert torch.equal(resumed.memory.extra, straight.memory.extra)
    _, nets = checkpoint.load_team(tmp_path / "run")  # the agents' own networks: all execution needs
    res = evaluate_nets(nets, [c.team], c.scenario, EvalConfig(trials=16))[0]
    assert res.score.shape == (16,)


def test_a_checkpoint_without_a_mixer_is_refused(tmp_path):
    paper = dataclasses.replace(cfg(0), learner=dataclasses.replace(QMIX_SMALL, algorithm="paper")).validate()
    tr = train([paper])
    with pytest.raises(ValueError, match="mixer"):
        make_trainer([cfg(0)]).load_run_state(0, tr.run_state(0))


def test_guided_qmix_keeps_the_guidance_targets_then_the_states():
    """One round without updates plays the same episodes in all three learners (the same networks act), so
    guided_qmix's columns are the guided learner's targets, then QMIX's s and s'."""
    def one_round(algorithm):
        tr = make_trainer([cfg(s, episodes=4, learning_starts=10**6, **{**GUIDED_QMIX, "algorithm": algorithm})
                           for s in (0, 1)])
        tr.run_round()
        return tr
    both, guided, qmix = one_round("guided_qmix"), one_round("guided"), one_round("qmix")
    assert isinstance(both, GuidedDQN) and both.state_at == both.p and qmix.state_at == 0
    assert both.memory.extra.shape[-1] == both.p + 2 * both.state_dim
    assert both.curves == guided.curves == qmix.curves
    assert torch.equal(both.memory.extra[..., :both.p], guided.memory.extra)
    assert torch.equal(both.memory.extra[..., both.p:], qmix.memory.extra)
