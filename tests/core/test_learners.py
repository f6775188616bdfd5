"""The learners by name (core.learning.learner): the named learners and their dict forms, old configs,
and the guided learner (core/learning/algorithms/guided.py) held to the properties every learner has (stacked ==
alone, exact resume) and to a loop reference of its loss and of the targets it stores."""

import dataclasses

import numpy as np
import pytest
import torch

from core.learning import checkpoint
from core.learning.algorithms.guided import GuidedDQN
from core.learning.config import (
    DEFAULT_LEARNER,
    LEARNERS,
    LearnerParams,
    TrainConfig,
    config_from_dict,
    learner_from_dict,
)
from core.learning.learner import TRAINERS, make_trainer
from core.model import env
from core.potential.exact import problem_for, solve
from core.potential.qstar import deviation_q
from core.spec import presets
from core.spec.specs import AgentSpec, ScenarioSpec, SpecError, TeamSpec, to_dict

SMALL = dict(hidden=(32,), batch_size=32, buffer_size=2000, learning_starts=64, num_envs=4, target_every=50)
GUIDED = LearnerParams(algorithm="guided", inputs=("clock",), horizon="finite", guide_fraction=0.5,
                       guide_anchor=0.5, **SMALL)


def cfg(seed=0, team=None, episodes=16, reward="belief", lp=GUIDED, horizon=6, houses=3):
    sc = dataclasses.replace(presets.DISASTER_RELIEF, horizon=horizon, houses=houses).validate()
    return TrainConfig(sc, team or presets.fig4_team(1), episodes=episodes, seed=seed, reward=reward,
                       learner=lp).validate()


def train(configs):
    return make_trainer(configs).run()


def test_named_learners_and_their_dict_forms():
    assert learner_from_dict("paper") == LearnerParams() == LEARNERS["paper"]
    assert learner_from_dict({"algorithm": "paper"}) == LearnerParams()
    assert learner_from_dict({}) == LEARNERS[DEFAULT_LEARNER]
    assert learner_from_dict({"lr": 1e-3}) == dataclasses.replace(LEARNERS[DEFAULT_LEARNER], lr=1e-3)
    assert TrainConfig(presets.DISASTER_RELIEF, presets.fig4_team(1)).learner == LEARNERS[DEFAULT_LEARNER]
    assert set(TRAINERS) == set(LEARNERS)
    for name, lp in LEARNERS.items():
        assert lp.validate() == lp and lp.algorithm == name
        assert type(make_trainer([cfg(lp=dataclasses.replace(lp, **SMALL), episodes=4)])) is TRAINERS[name]


def test_configs_stored_before_learners_had_names_keep_their_learner():
    old = to_dict(cfg(lp=LearnerParams(**SMALL)))
    for mixer, algorithm in (("none", "paper"), ("vdn", "vdn")):
        lp = {k: v for k, v in old["learner"].items() if not k.startswith("guide") and k != "algorithm"}
        back = config_from_dict({**old, "learner": {**lp, "mixer": mixer}})
        assert back.learner.algorithm == algorithm and back.learner.hidden == (32,)
    with pytest.raises(SpecError) as e:
        learner_from_dict({"mixer": "qmix"})
    assert e.value.field == "learner.mixer"


@pytest.mark.parametrize("bad,field", [({"algorithm": "mappo"}, "learner.algorithm"), (3, "learner"),
                                       ({"mixer_embed": 0}, "learner.mixer_embed"),
                                       ({"guide_anchor": -1.0}, "learner.guide_anchor"),
                                       ({"guide_target": "truth"}, "learner.guide_target"),
                                       ({"guide_fraction": 2.0}, "learner.guide_fraction"),
                                       ({"guide_loss": "some"}, "learner.guide_loss"),
                                       ({"eps_restart": 1.5}, "learner.eps_restart")])
def test_a_bad_learner_names_the_field(bad, field):
    with pytest.raises(SpecError) as e:
        learner_from_dict(bad).validate()
    assert e.value.field == field


def test_guided_eps_restart_reschedules_only_the_td_phase():
    """With eps_restart, ε follows the paper's schedule through the guidance phase, jumps to eps_restart at
    the TD phase's first episode and anneals linearly back to eps_end over eps_fraction of the TD phase;
    without it the schedule is the paper's throughout (the curve's epsilon column, round by round)."""
    lp = dataclasses.replace(GUIDED, eps_restart=0.4, eps_end=0.1, eps_fraction=0.5)
    tr = make_trainer([cfg(lp=lp, episodes=32)])  # 8 rounds of 4 episodes; the TD phase from episode 16
    seen = []
    for _ in range(tr.total_rounds):
        seen.append(tr.epsilon())
        tr.run_round()
    # guidance: 1.0 -> 0.1 over the first 16 episodes (the paper's, eps_fraction of all 32)
    assert seen[:4] == pytest.approx([1.0 + e / 16 * (0.1 - 1.0) for e in (0, 4, 8, 12)])
    # TD phase: 0.4 -> 0.1 over eps_fraction * 16 = 8 episodes, then 0.1
    assert seen[4:] == pytest.approx([0.4, 0.25, 0.1, 0.1])
    plain = make_trainer([cfg(lp=dataclasses.replace(lp, eps_restart=0.0), episodes=32)])
    assert plain.epsilon() == 1.0
    for _ in range(4):
        plain.run_round()
    assert plain.episodes_done == 16 and plain.epsilon() == pytest.approx(0.1)


def test_guided_stacked_matches_alone():
    configs = [cfg(0, presets.fig4_team(1)), cfg(1, presets.fig4_team(2, noisy=True)),
               cfg(2, presets.fig4_team(0), reward="system")]
    stacked = train(configs)
    for k, c in enumerate(configs):
        alone = train([c])
        assert stacked.curves[k] == alone.curves[0]
        n = c.team.n
        for ps, pa in zip(stacked.online.parameters(), alone.online.parameters(), strict=True):
            torch.testing.assert_close(ps[k * n:(k + 1) * n], pa, rtol=1e-5, atol=1e-6)


def test_guided_resumes_exactly(tmp_path):
    c = cfg(5, episodes=32)
    straight = train([c])
    part = make_trainer([c])
    for _ in range(3):
        part.run_round()
    checkpoint.save(part, 0, tmp_path / "run")
    resumed = checkpoint.resume([tmp_path / "run"])
    assert isinstance(resumed, GuidedDQN)
    while not resumed.finished:
        resumed.run_round()
    assert resumed.curves[0] == straight.curves[0]
    for pr, ps in zip(resumed.online.parameters(), straight.online.parameters(), strict=True):
        torch.testing.assert_close(pr, ps, rtol=0, atol=0)
    torch.testing.assert_close(resumed.memory.extra, straight.memory.extra, rtol=0, atol=0)


def test_the_targets_beside_each_transition_are_the_potentials_at_the_true_state():
    c = cfg(3, episodes=4, horizon=5)
    tr = make_trainer([c])
    sol = solve(problem_for(c.scenario, c.team, evaluation=False))
    state = env.reset(tr.episode_keys(0), tr.params)
    levels = [state.levels]
    tr.run_round()  # the same episodes: replay their true levels step by step with the actions stored
    E, n, h = tr.E, tr.n, c.scenario.horizon
    acts = tr.memory.act[:, :E * h].reshape(n, h, E).permute(2, 0, 1).numpy()  # [E, n, h] (networks are agents)
    for t in range(h):
        state, _ = env.step(state, acts[:, :, t], tr.params)
        levels.append(state.levels)
    extra = tr.memory.extra[:, :E * h].reshape(n, h, E, -1)  # [agent, t, episode, house]
    for t in range(h):
        want = deviation_q(sol, t, levels[t])  # [E, n, p]
        np.testing.assert_allclose(extra[:, t].permute(1, 0, 2).numpy(), want, rtol=1e-6, atol=1e-5)


def _reference_loss(tr, idx, guiding: bool):
    """The guided loss of one minibatch written out per network and sample: the guidance alone in the
    guidance phase, else the TD loss plus guide_anchor times the guidance."""
    total, m = torch.zeros(()), tr.memory
    for g in range(tr.G):
        for j in idx[g]:
            q = tr.online(m.obs[None, None, g, j].expand(tr.G, 1, -1))[g, 0]
            d = q - m.extra[g, j]
            if tr.lp.guide_loss == "centered":
                d = d - sum(d) / len(d)
            guide = (d**2).mean()
            if guiding:
                total = total + guide / len(idx[g])
                continue
            with torch.no_grad():
                v = m.cont[g, j] * tr.target(m.nxt[None, None, g, j].expand(tr.G, 1, -1))[g, 0].max()
            td = (q[m.act[g, j]] - (m.rew[g, j] + tr.gamma * v)) ** 2
            total = total + (td + tr.lp.guide_anchor * guide) / len(idx[g])
    return total


@pytest.mark.parametrize("guide_loss", ["all", "centered"])
@pytest.mark.parametrize("episodes,guiding", [(16, False), (48, True)])
def test_guided_loss_equals_a_loop_reference(episodes, guiding, guide_loss):
    """After the guidance phase (16 of 16 episodes done) and in it (a run of 48 stopped at 16)."""
    lp = dataclasses.replace(GUIDED, guide_loss=guide_loss)
    configs = [cfg(s, episodes=episodes, reward=r, lp=lp) for s, r in ((0, "belief"), (1, "system"))]
    tr = make_trainer(configs)
    while tr.episodes_done < 16:
        tr.run_round()
    assert tr.guiding() is guiding
    idx = tr.memory.indices(tr.sample_keys, tr.updates, tr.lp.batch_size)
    tr.opt.step = lambda: None
    tr.update()
    got = [p.grad.clone() for p in tr.online.parameters()]
    tr.online.zero_grad(set_to_none=True)
    _reference_loss(tr, idx, guiding).backward()
    for a, p in zip(got, tr.online.parameters(), strict=True):
        torch.testing.assert_close(a, p.grad, rtol=1e-4, atol=1e-6)


def test_the_guidance_phase_ends_at_its_share_and_the_target_starts_from_it():
    tr = make_trainer([cfg(episodes=40)])
    phases = []
    while not tr.finished:
        phases.append((tr.progress, tr.guiding()))
        tr.run_round()
        same = all(torch.equal(a, b) for a, b in zip(tr.target.parameters(), tr.online.parameters(), strict=True))
        crossed = phases[-1][1] and not tr.guiding()
        assert same or not crossed  # after the round that crossed 50%, the target is the guided network
    assert [g for _, g in phases] == [f < 0.5 for f, _ in phases]
    assert any(g for _, g in phases) and not all(g for _, g in phases)


def test_beyond_the_exact_budget_a_run_trains_on_td_alone():
    big = TeamSpec(tuple(AgentSpec(fire=f, rescue=r) for f, r in ((1, 2), (2, 1), (3, 3), (1, 1)))).validate()
    c = cfg(0, team=big, houses=5, episodes=24)  # 25^5 states: beyond the solver
    tr = train([c])
    assert tr.guidance() == [{"guided": False, "reason": "beyond the exact potential's budget: TD only"}]
    assert (tr.memory.extra == 0).all() and tr.updates > 0


def test_belief_targets_average_the_potential_over_the_agents_own_beliefs():
    lp = dataclasses.replace(GUIDED, guide_target="belief", guide_samples=8)
    c = cfg(4, episodes=8, lp=lp)
    tr = make_trainer([c])
    state = env.reset(tr.episode_keys(0), tr.params)
    on = np.ones(tr.params.batch, bool)
    # beliefs that are the true state: every sample is the true state, the target the true state's
    sure = np.eye(c.scenario.levels)[state.levels][:, None].repeat(tr.n, 1)  # [B, n, p, D, L]
    exact_state = dataclasses.replace(state, belief=sure, belief_lm=None)
    np.testing.assert_allclose(tr.belief_targets(exact_state, 0, on), tr.qstar.deviation(0, state.levels, tr._slot),
                               rtol=0, atol=1e-12)
    again = tr.belief_targets(state, 3, on)
    np.testing.assert_array_equal(tr.belief_targets(state, 3, on), again)  # counter-based: the same draws


def test_belief_targets_converge_to_the_expectation_under_the_product_of_the_beliefs():
    """Many samples: the mean over the agent's belief, houses and demands independent, within 5 sigma of the
    exact expectation enumerated over every state (2 houses, 3 levels: 81 states)."""
    sc = ScenarioSpec(houses=2, levels=3, horizon=4, discount=0.9).validate()
    team = TeamSpec(tuple(AgentSpec(fire=f, rescue=r) for f, r in ((1, 2), (2, 1)))).validate()
    lp = dataclasses.replace(GUIDED, guide_target="belief", guide_samples=1024)
    tr = make_trainer([TrainConfig(sc, team, episodes=4, seed=2, learner=lp).validate()])
    state = env.reset(tr.episode_keys(0), tr.params)
    state, _ = env.step(state, np.zeros((tr.params.batch, 2), dtype=np.int64), tr.params)  # beliefs not uniform
    on = np.ones(tr.params.batch, bool)
    got = tr.belief_targets(state, 1, on)  # [B, n, p]
    pb = tr.qstar.problem
    lv = pb.level_table.astype(np.int64)  # [S, q, D]
    every = tr.qstar.deviation(1, lv, np.zeros(len(lv), dtype=np.int64))  # [S, n, p]
    for b in range(tr.params.batch):
        for i in range(2):
            w = np.ones(len(lv))
            for h in range(2):
                for d in range(sc.demands):
                    w *= state.belief[b, i, h, d, lv[:, h, d]]
            mean = (w[:, None] * every[:, i]).sum(0)
            sd = np.sqrt((w[:, None] * (every[:, i] - mean) ** 2).sum(0) / 1024)
            assert (np.abs(got[b, i] - mean) <= 5 * sd + 1e-9).all(), (b, i, got[b, i], mean, sd)


@pytest.mark.parametrize("anchor", [0.0, 0.5])
def test_the_targets_are_kept_while_a_loss_reads_them(anchor):
    """Past the guidance phase only guide_anchor > 0 reads the targets: with 0 the rows after it keep zeros (the
    potential is not evaluated for nothing), with 0.5 every row keeps the potential's values."""
    tr = make_trainer([cfg(0, episodes=16, lp=dataclasses.replace(GUIDED, guide_anchor=anchor))])
    E, h, guided_rows = tr.E, tr.scenario.horizon, 0
    while not tr.finished:
        guiding = tr.guiding()
        tr.run_round()
        start = (tr.rounds_done - 1) * E * h
        rows = tr.memory.extra[:, start:start + E * h]
        assert bool((rows != 0).any()) is (guiding or anchor > 0)
        guided_rows += guiding
    assert 0 < guided_rows < tr.rounds_done
