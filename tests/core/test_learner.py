"""Learner: stacking equals training alone, determinism, resume, and that learning happens."""

import dataclasses

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from core.evaluation.evaluate import EvalConfig, evaluate_baselines, evaluate_nets
from core.experiments.configs import build_config
from core.learning import checkpoint
from core.learning import inputs as agent_inputs
from core.learning.config import LearnerParams, TrainConfig, epsilon_at
from core.learning.curves import curve_table
from core.learning.learner import make_trainer
from core.learning.trainer import Trainer
from core.model import env, rng
from core.spec import presets
from core.spec.specs import SpecError
from core.stats import rolling

SMALL = LearnerParams(hidden=(32,), batch_size=32, buffer_size=2000, learning_starts=64, num_envs=4,
                      target_every=50)


def small_config(seed=0, team=None, episodes=16, reward="belief", horizon=8):
    p = presets.get_preset("disaster-relief")
    sc = dataclasses.replace(p.scenario, horizon=horizon).validate()
    return TrainConfig(sc, team or p.team, episodes=episodes, seed=seed, reward=reward, learner=SMALL).validate()


def train(configs):
    return make_trainer(configs).run()


def test_stacked_runs_match_runs_trained_alone():
    configs = [small_config(0, presets.fig4_team(1)), small_config(1, presets.fig4_team(2, noisy=True)),
               small_config(2, presets.fig4_team(0), reward="system")]
    stacked = train(configs)
    for k, cfg in enumerate(configs):
        alone = train([cfg])
        assert [r["system_score"] for r in stacked.curves[k]] == [r["system_score"] for r in alone.curves[0]]
        assert [r["agent_belief_rewards"] for r in stacked.curves[k]] == \
            [r["agent_belief_rewards"] for r in alone.curves[0]]
        n = cfg.team.n
        for ps, pa in zip(stacked.online.parameters(), alone.online.parameters(), strict=True):  # bit for bit
            assert torch.equal(ps[k * n:(k + 1) * n], pa)
            for key in ("exp_avg", "exp_avg_sq"):
                assert torch.equal(stacked.opt.state[ps][key][k * n:(k + 1) * n], alone.opt.state[pa][key])


def test_same_seed_same_curve_and_evaluation():
    a, b = train([small_config(3)]), train([small_config(3)])
    assert a.curves == b.curves
    ec = EvalConfig(trials=64)
    ra = evaluate_nets(a.online, [a.configs[0].team], a.scenario, ec)[0]
    rb = evaluate_nets(b.online, [b.configs[0].team], b.scenario, ec)[0]
    np.testing.assert_array_equal(ra.score, rb.score)
    np.testing.assert_array_equal(ra.completion_step, rb.completion_step)
    c = train([small_config(4)])
    assert c.curves != a.curves  # a different seed is a different run


def test_resume_from_checkpoint_continues_exactly(tmp_path):
    cfg = small_config(5, episodes=32)
    straight = train([cfg])
    part = make_trainer([cfg])
    for _ in range(3):
        part.run_round()
    checkpoint.save(part, 0, tmp_path / "run")
    resumed = checkpoint.resume([tmp_path / "run"])
    assert resumed.episodes_done == 12
    while not resumed.finished:
        resumed.run_round()
    assert resumed.curves[0] == straight.curves[0]
    for pr, ps in zip(resumed.online.parameters(), straight.online.parameters(), strict=True):
        torch.testing.assert_close(pr, ps)


def test_checkpoint_round_trip(tmp_path):
    tr = train([small_config(6)])
    checkpoint.save(tr, 0, tmp_path / "r", {"code_version": "test"})
    cfg, net = checkpoint.load_team(tmp_path / "r")
    assert cfg == tr.configs[0]
    for a, b in zip(net.parameters(), tr.online.parameters(), strict=True):
        torch.testing.assert_close(a, b)
    _, doc = checkpoint.read_config(tmp_path / "r")
    assert doc["code_version"] == "test" and doc["episodes_done"] == 16 and doc["finished"]


def test_trained_team_beats_random_clearly():
    """A real learning test: 1200 episodes of a 3-agent team on the 3-house disaster-relief scenario."""
    p = presets.get_preset("disaster-relief")
    sc = dataclasses.replace(p.scenario, horizon=20).validate()
    lp = LearnerParams(hidden=(64,), num_envs=8, learning_starts=500)
    cfg = TrainConfig(sc, presets.uniform_team(3), episodes=1200, seed=0, learner=lp, reward="system").validate()
    tr = train([cfg])
    ec = EvalConfig(trials=1000)
    team = evaluate_nets(tr.online, [cfg.team], sc, ec)[0].summary()
    rand = evaluate_baselines(sc, cfg.team, ec)["random"].summary()
    assert team["ci95"][0] > rand["ci95"][1], (team, rand)  # statistically clear
    assert team["mean"] > rand["mean"] + 1.0, (team, rand)  # and wide: ~30% above random


def test_epsilon_schedule_and_rolling_stats():
    lp = LearnerParams(eps_start=1.0, eps_end=0.1, eps_fraction=0.5)
    assert epsilon_at(lp, 0, 100) == 1.0
    assert epsilon_at(lp, 25, 100) == pytest.approx(0.55)
    assert epsilon_at(lp, 50, 100) == pytest.approx(0.1) == epsilon_at(lp, 99, 100)
    x = np.random.default_rng(0).normal(size=57)
    m, s = rolling(x, 20)
    for i in (0, 5, 19, 20, 56):
        w = x[max(0, i - 19): i + 1]
        assert m[i] == pytest.approx(w.mean()) and s[i] == pytest.approx(w.std(), abs=1e-9)


def test_curve_table_has_rolling_columns():
    tr = train([small_config(7)])
    rows = curve_table(tr.curves[0])
    assert len(rows) == 16 and rows[0]["episode"] == 0
    assert {"system_score_mean20", "belief_reward_std20", "belief_reward_a2", "epsilon"} <= set(rows[0])


def test_stacking_rejects_mismatched_runs():
    a = small_config(0)
    b = dataclasses.replace(a, episodes=32).validate()
    with pytest.raises(ValueError, match="stacked"):
        make_trainer([a, b])


@pytest.mark.parametrize("field,value", [("episodes", 0), ("reward", "money"), ("seed", -1)])
def test_bad_train_config_names_the_field(field, value):
    with pytest.raises(SpecError) as e:
        dataclasses.replace(small_config(), **{field: value}).validate()
    assert field in str(e.value)


# -- options of issue 12: extra inputs, finite horizon, Double DQN / Huber, VDN (and later ones)

OPTIONS = {
    "inputs+finite": dict(inputs=("heard", "clock"), horizon="finite"),
    "double+huber": dict(target="double", loss="huber"),
    "vdn": dict(algorithm="vdn", inputs=("heard",)),
    "n_step": dict(n_step=3),
    "lr_schedule": dict(lr_schedule="linear"),
    "updates_per_step": dict(updates_per_step=3),
    "qmix": dict(algorithm="qmix", inputs=("heard",), mixer_embed=8),  # its mixers: tests/core/test_qmix.py
}


def option_config(seed, opts, team=None, reward="belief", episodes=16):
    c = small_config(seed, team, episodes=episodes, reward=reward)
    return dataclasses.replace(c, learner=dataclasses.replace(SMALL, **opts)).validate()


@pytest.mark.parametrize("name", list(OPTIONS))
def test_options_stacked_match_alone(name):
    opts = OPTIONS[name]
    configs = [option_config(0, opts, presets.fig4_team(1)), option_config(1, opts, presets.fig4_team(2, noisy=True)),
               option_config(2, opts, presets.fig4_team(0), reward="system")]
    stacked = train(configs)
    for k, cfg in enumerate(configs):
        alone = train([cfg])
        assert stacked.curves[k] == alone.curves[0]
        n = cfg.team.n
        for ps, pa in zip(stacked.online.parameters(), alone.online.parameters(), strict=True):
            torch.testing.assert_close(ps[k * n:(k + 1) * n], pa, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("name", list(OPTIONS))
def test_options_resume_exactly_and_evaluate(tmp_path, name):
    cfg = option_config(5, OPTIONS[name], episodes=32)
    straight = train([cfg])
    part = make_trainer([cfg])
    for _ in range(3):
        part.run_round()
    checkpoint.save(part, 0, tmp_path / "run")
    resumed = checkpoint.resume([tmp_path / "run"])
    while not resumed.finished:
        resumed.run_round()
    assert resumed.curves[0] == straight.curves[0]
    for pr, ps in zip(resumed.online.parameters(), straight.online.parameters(), strict=True):
        torch.testing.assert_close(pr, ps, rtol=0, atol=0)
    for br, bs in ((resumed.memory.obs, straight.memory.obs), (resumed.memory.cont, straight.memory.cont)):
        torch.testing.assert_close(br, bs, rtol=0, atol=0)
    _, net = checkpoint.load_team(tmp_path / "run")  # the saved network knows its inputs
    assert net.inputs == cfg.learner.inputs


def test_extra_inputs_are_what_each_agent_received():
    """heard: teammate j's one-hot house iff i received j's message; clock: one-hot step. Loop reference."""
    sc = presets.DISASTER_RELIEF
    team = presets.fig4_team(1)
    params = env.make_params(sc, team, 6)
    state = env.reset(rng.seed_keys(3, 6), params)
    x0 = agent_inputs.extra_inputs(state, sc.houses, ("heard", "clock"), sc.horizon)
    assert x0.shape == (6, 3, 2 * 3 + 30) and not x0[..., :6].any() and (x0[..., 6] == 1).all()
    actions = np.random.default_rng(0).integers(0, 3, (6, 3))
    state, info = env.step(state, actions, params)
    x = agent_inputs.extra_inputs(state, sc.houses, ("heard", "clock"), sc.horizon)
    for b in range(6):
        for i in range(3):
            ref = []
            for j in range(3):
                if j != i:
                    ref.extend(np.eye(3)[actions[b, j]] * info.heard[b, i, j])
            np.testing.assert_array_equal(x[b, i, :6], ref)
            assert x[b, i, 6:].argmax() == 1 and x[b, i, 6:].sum() == 1
    v = agent_inputs.observation_vector(state, ("heard", "clock"), sc.horizon)
    np.testing.assert_array_equal(v[..., :30], agent_inputs.observation_vector(state.belief))
    np.testing.assert_array_equal(v[..., 30:], x)
    assert info.heard[..., ~np.eye(3, dtype=bool)].any() and not info.heard[..., ~np.eye(3, dtype=bool)].all()


def test_finite_horizon_never_bootstraps_from_the_last_step():
    cfg = option_config(8, OPTIONS["inputs+finite"], episodes=8)
    tr = train([cfg])
    h = cfg.scenario.horizon
    obs, cont = tr.memory.obs[:, :tr.memory.size], tr.memory.cont[:, :tr.memory.size]
    step = obs[..., -h:].argmax(-1)  # the clock of the state the transition left from
    assert ((step == h - 1) == (cont == 0)).all() and (cont == 0).any()
    assert tr.gamma == cfg.scenario.discount  # finite: the scenario's discount, uncapped
    default = train([small_config(8, episodes=8)])
    assert (default.memory.cont[:, :default.memory.size] == 1).all()


def reference_loss(tr: Trainer, idx: np.ndarray) -> torch.Tensor:
    """The TD loss of one minibatch written out per run, agent and sample (no stacking tricks)."""
    lp, n, total = tr.lp, tr.n, torch.zeros(())
    for k in range(tr.K):
        terms = {}
        for i in range(n):
            g = k * n + i
            for s, j in enumerate(idx[g]):
                q = tr.online(tr.memory.obs[None, None, g, j].expand(tr.G, 1, -1))[g, 0]
                with torch.no_grad():
                    qn = tr.target(tr.memory.nxt[None, None, g, j].expand(tr.G, 1, -1))[g, 0]
                    a_next = (tr.online(tr.memory.nxt[None, None, g, j].expand(tr.G, 1, -1))[g, 0].argmax()
                              if lp.target == "double" else qn.argmax())
                    v = tr.memory.cont[g, j] * qn[a_next]
                terms.setdefault(s, []).append((q[tr.memory.act[g, j]], tr.memory.rew[g, j], v))
        bs = len(terms)
        if lp.algorithm == "vdn":
            pairs = [(sum(t[0] for t in ts), sum(t[1] for t in ts) / n + tr.gamma * sum(t[2] for t in ts))
                     for ts in terms.values()]
        else:
            pairs = [(t[0], t[1] + tr.gamma * t[2]) for ts in terms.values() for t in ts]
        for q, y in pairs:
            err = torch.nn.functional.smooth_l1_loss(q, y) if lp.loss == "huber" else (q - y) ** 2
            if lp.loss == "hysteretic" and y < q:
                err = lp.hysteretic_beta * err
            total = total + err / bs
    return total


@pytest.mark.parametrize("opts", [{}, {"algorithm": "vdn"}, {"target": "double", "loss": "huber"},
                                  {"loss": "hysteretic", "hysteretic_beta": 0.3}, {"n_step": 3},
                                  {"algorithm": "vdn", "n_step": 2},
                                  {"algorithm": "vdn", "inputs": ("clock",), "horizon": "finite"}])
def test_update_gradient_equals_loop_reference(opts):
    configs = [option_config(s, opts, episodes=16, reward=r) for s, r in ((0, "belief"), (1, "system"))]
    tr = train(configs)  # fills the memories; update() is then replayed with Adam's step switched off
    u = rng.uniform(rng.derive(np.repeat(tr.net_keys[::tr.n], tr.n) if tr.lp.algorithm == "vdn" else tr.net_keys,
                               tr.updates), 0, (tr.lp.batch_size,))
    idx = np.minimum((u * tr.memory.size).astype(np.int64), tr.memory.size - 1)
    if tr.lp.algorithm == "vdn":
        assert (idx.reshape(tr.K, tr.n, -1) == idx.reshape(tr.K, tr.n, -1)[:, :1]).all()  # joint samples
    tr.opt.step = lambda: None
    tr.update()
    got = [p.grad.clone() for p in tr.online.parameters()]
    tr.online.zero_grad(set_to_none=True)
    reference_loss(tr, idx).backward()
    for g, p in zip(got, tr.online.parameters(), strict=True):
        torch.testing.assert_close(g, p.grad, rtol=1e-4, atol=1e-6)


def test_linear_lr_schedule_reaches_adam_round_by_round():
    cfg = option_config(0, {"lr_schedule": "linear"}, episodes=16)  # 4 rounds of 4 episodes
    tr, seen = make_trainer([cfg]), []
    step = tr.opt.step
    tr.opt.step = lambda: (seen.append((tr.rounds_done, tr.opt.lr)), step())[1]
    tr.run()
    by_round = dict(seen)
    assert set(by_round) == {1, 2, 3}  # round 0's 32 transitions per agent are before learning_starts (64)
    assert by_round == {r: pytest.approx(SMALL.lr * (1 - r / 4)) for r in (1, 2, 3)}
    assert all(lr == by_round[r] for r, lr in seen)  # one step size per round
    const = make_trainer([option_config(0, {}, episodes=16)])
    assert const.learning_rate() == SMALL.lr


def test_updates_per_step_multiplies_the_minibatches_not_the_episodes():
    one, three = (train([option_config(0, {"updates_per_step": u}, episodes=16)]) for u in (1, 3))
    assert one.updates > 0 and three.updates == 3 * one.updates
    assert three.env_steps == one.env_steps and len(three.curves[0]) == len(one.curves[0]) == 16
    assert three.curves[0][:8] == one.curves[0][:8]  # rounds 0-1 act before the first update (learning_starts)
    assert not all(torch.equal(a, b) for a, b in zip(one.online.parameters(), three.online.parameters(), strict=True))


@pytest.mark.parametrize("n_step", [2, 3, 20])
@pytest.mark.parametrize("opts", [{}, {"inputs": ("clock",), "horizon": "finite"}])
def test_n_step_transitions_equal_their_one_step_sums(opts, n_step):
    """Loop reference: with no update in the round (learning_starts beyond it) both learners play the same
    episodes, so each n-step row is the one-step rows t0..t0+m-1 of the same network and episode summed with
    γ^k, its next inputs those m steps on, cont γ^(m-1), or 0 where a finite horizon's last step is in it
    (m = min(n_step, h - t0): shorter at the end; 20 > h: every row runs to the end)."""
    def one_round(n):
        lp = dataclasses.replace(SMALL, learning_starts=10**6, n_step=n, **opts)
        return train([dataclasses.replace(small_config(s, reward=r), learner=lp, episodes=SMALL.num_envs).validate()
                      for s, r in ((0, "belief"), (1, "system"))])

    one, many = one_round(1), one_round(n_step)
    h, E, g = one.scenario.horizon, one.E, one.gamma
    assert many.memory.size == one.memory.size == h * E
    for t0 in range(h):
        m = min(n_step, h - t0)
        rows = slice(t0 * E, (t0 + 1) * E)  # stored in step order in both: the window's first step first
        want = sum(g**k * one.memory.rew[:, (t0 + k) * E:(t0 + k + 1) * E].double() for k in range(m))
        torch.testing.assert_close(many.memory.rew[:, rows].double(), want, rtol=1e-6, atol=1e-6)
        end = t0 + m - 1
        assert torch.equal(many.memory.obs[:, rows], one.memory.obs[:, rows])
        assert torch.equal(many.memory.act[:, rows], one.memory.act[:, rows])
        assert torch.equal(many.memory.nxt[:, rows], one.memory.nxt[:, end * E:(end + 1) * E])
        cont = 0.0 if opts.get("horizon") == "finite" and end == h - 1 else g ** (m - 1)
        assert torch.allclose(many.memory.cont[:, rows], torch.full_like(many.memory.cont[:, rows], cont))
    assert many.curves == one.curves  # the episodes themselves are the same


@pytest.mark.parametrize("field,value,name", [
    ("inputs", ("bogus",), "learner.inputs[0]"), ("inputs", "heard", "learner.inputs"),
    ("horizon", "finite", "learner.horizon"), ("horizon", "forever", "learner.horizon"),
    ("target", "triple", "learner.target"), ("loss", "l1", "learner.loss"), ("algorithm", "mappo", "learner.algorithm"),
    ("n_step", 0, "learner.n_step"), ("n_step", 51, "learner.n_step"),
    ("lr_schedule", "cosine", "learner.lr_schedule"), ("updates_per_step", 0, "learner.updates_per_step")])
def test_bad_learner_option_names_the_field(field, value, name):
    with pytest.raises(SpecError) as e:
        dataclasses.replace(SMALL, **{field: value}).validate()
    assert e.value.field == name


def test_inputs_are_canonical_and_a_belief_alone_is_refused():
    lp = dataclasses.replace(SMALL, inputs=["clock", "heard", "clock"]).validate()
    assert lp.inputs == ("heard", "clock")
    tr = make_trainer([option_config(0, {"inputs": ("heard",)}, episodes=4)])
    state = env.reset(tr.episode_keys(0), tr.params)
    with pytest.raises(ValueError, match="EnvState"):
        tr.q_values(state.belief)
    assert tr.q_values(state).shape == (4, 3, 3)


@settings(max_examples=25, deadline=None)
@given(num_envs=st.sampled_from([1, 2, 3, 8]), n_step=st.integers(1, 4), train_every=st.sampled_from([1, 2, 3, 5]),
       updates_per_step=st.integers(1, 2), learning_starts=st.sampled_from([0, 1, 5, 7, 13, 40, 100]),
       buffer_size=st.sampled_from([5, 50, 1000]), horizon=st.sampled_from([2, 3, 5]), episodes=st.integers(1, 12))
def test_gradient_updates_is_what_the_trainer_makes(num_envs, n_step, train_every, updates_per_step,
                                                    learning_starts, buffer_size, horizon, episodes):
    """TrainConfig.gradient_updates (known before training, behind `untrained()`'s warning) equals the Trainer's
    count at the end, whatever the n_step window, memory size and schedule; learning_starts 0 never samples an
    empty memory."""
    lp = LearnerParams(hidden=(4,), batch_size=4, target_every=10, num_envs=num_envs, n_step=n_step,
                       train_every=train_every, updates_per_step=updates_per_step,
                       learning_starts=learning_starts, buffer_size=buffer_size)
    cfg = dataclasses.replace(build_config("firefighting-classic", horizon=horizon), learner=lp,
                              episodes=episodes)
    t = make_trainer([cfg])
    while not t.finished:
        t.run_round()
    assert t.updates == cfg.gradient_updates
    assert (cfg.untrained() is None) == (t.updates > 0)
    if t.updates == 0:  # the line names the knob that stopped it: the memory never filled, or no update step came
        assert ("learner.learning_starts" if t.memory.size < lp.first_update_at else "learner.train_every") \
            in cfg.untrained().split(" is more than")[0]


def test_a_budget_that_never_trains_says_so():
    cfg = build_config("firefighting-classic", horizon=2)  # the preset's 300 episodes
    assert cfg.gradient_updates == 0
    assert cfg.untrained() == (
        "learner.learning_starts 1000 is more than the 608 transitions per agent that 300 episodes of horizon 2 "
        "store: no gradient update, the networks keep their initial weights (train more episodes or lower "
        "learner.learning_starts)")
    assert dataclasses.replace(cfg, episodes=3000).untrained() is None
