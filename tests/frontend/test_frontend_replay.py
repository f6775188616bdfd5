"""The Replay view in headless Chromium against a real `htlab serve`, as a new user would use it: a run trained
and evaluated through the API (the session's `trained` runs), its run page, a replay opened from the trial
picker (by keyboard) and from a click on a histogram bar; play, pause, step by keyboard, scrub, switch policy
(the same initial state), reload the shareable URL onto the same step. What the page shows for a step equals
the API's numbers. Every test fails on a console error or a request leaving the server (conftest.py)."""

from __future__ import annotations

import re

import pytest
from dash_helpers import shot, tab_to

pytestmark = pytest.mark.browser
expect = pytest.importorskip("playwright.sync_api").expect

# every text the polite live region is given, in order (dom.js announce() empties it first)
RECORD_ANNOUNCER = """() => { window.__said = []; const box = document.getElementById('announcer');
  new MutationObserver(() => { const t = box.textContent.trim(); if (t) window.__said.push(t); })
    .observe(box, { childList: true, characterData: true, subtree: true }); }"""


def episode(server, run_id: int, trial: int, policy: str) -> dict:
    return server.get(f"/api/runs/{run_id}/episode?trial={trial}&policy={policy}")


def at_step(page, t: int):
    expect(page.locator('[data-view="replay"]')).to_have_attribute("data-t", str(t))


def shown_step(page) -> dict:
    """What the page shows for the current step, read from its text (the table, the stats, the agent cards)."""
    return page.evaluate("""() => {
      const txt = (el) => el ? el.textContent.trim() : null;
      const houses = [...document.querySelectorAll('#rp-table tbody tr')].map((tr) => ({
        levels: [...tr.querySelectorAll('td[data-demand]')].map((td) => Number(td.textContent)),
        agents: txt(tr.querySelector('td[data-col="agents"]')) }));
      const agents = [...document.querySelectorAll('.rp-agent-card')].map((c) => ({
        at: txt(c.querySelector('[data-col="at"]')), observed: txt(c.querySelector('[data-col="observed"]')),
        reward: txt(c.querySelector('[data-col="belief-reward"]')),
        heard: [...c.querySelectorAll('.rp-heard li')].map((li) => [Number(li.dataset.from), li.dataset.outcome]),
        belief: [...c.querySelectorAll('table.rp-belief tbody tr')].map((tr) =>
          [...tr.querySelectorAll('td.rp-p')].map((td) => Number(td.firstChild.textContent))),
        truth: [...c.querySelectorAll('table.rp-belief tbody tr')].map((tr) =>
          [...tr.querySelectorAll('td.rp-p')].map((td) => td.classList.contains('truth'))) }));
      const stat = (k) => txt(document.querySelector(`#rp-stats [data-stat="${k}"] .value`));
      return { houses, agents, t: stat('t'), score: stat('score'), reward: stat('reward'), complete: stat('complete') };
    }""")


def fmt(x: float) -> str:
    """format.js num(x, 3)."""
    return str(int(x)) if float(x).is_integer() else f"{x:.3f}"


def close(text: str, x: float) -> bool:
    """A number shown with 3 decimals is x."""
    return abs(float(text) - x) <= 0.0005 + 1e-9


def assert_step_matches(page, ep: dict, t: int):
    s = ep["steps"][t]
    seen = shown_step(page)
    assert seen["t"] == f"{t} / {ep['horizon']}"
    assert close(seen["score"], s["score"])
    assert seen["reward"] == "—" if s["rewards"] is None else close(seen["reward"], s["rewards"]["system"])
    assert [h["levels"] for h in seen["houses"]] == s["levels"]
    names = [f"a{i}" for i in range(ep["agents"])]  # the presets' agent names
    for hh, house in enumerate(seen["houses"]):
        here = [names[i] for i, p in enumerate(s["positions"] or []) if p == hh]
        assert house["agents"] == (", ".join(here) if here else ("none" if s["positions"] else "not placed yet"))
    L, D = ep["levels"], ep["demands"]
    for i, card in enumerate(seen["agents"]):
        if s["positions"] is not None:
            assert card["at"] == f"at house {s['positions'][i] + 1}"
            obs = s["observations"][i]
            assert card["observed"] == ", ".join(f"{d} {obs[k]}" for k, d in enumerate(["fire", "rescue"][:D]))
            assert close(card["reward"], s["rewards"]["belief"][i])
            assert card["heard"] == [[m["from"], m["outcome"]] for m in s["messages"][i]]
        # belief: percent per house, demand-major then level; the true level of each house and demand marked
        want = [[round(100 * s["beliefs"][i][hh][k][lv]) for k in range(D) for lv in range(L)]
                for hh in range(len(s["levels"]))]
        got = card["belief"]
        pairs = [(a, b) for ra, rb in zip(got, want, strict=True) for a, b in zip(ra, rb, strict=True)]
        assert all(abs(a - b) <= 1 for a, b in pairs), (got, want)  # JS rounds halves up, Python to even
        assert card["truth"] == [[s["levels"][hh][k] == lv for k in range(D) for lv in range(L)]
                                 for hh in range(len(s["levels"]))]


def test_replay_from_the_trials_control_play_step_scrub_switch_and_reload(page, server, trained):
    rid = trained[0]
    ev = server.get(f"/api/runs/{rid}/evaluation")
    page.goto(f"{page.base}/#/run/{rid}")
    page.wait_for_selector("#replay-picker")
    expect(page.locator("#replay-trials tbody tr")).to_have_count(4 if any(t["failed"] for t in ev["trials"]) else 3)

    # by keyboard: the trial number, the policy left at team, then the "Replay trial 5" link
    tab_to(page, "el => el.closest && !!el.closest('#replay-picker') && el.type === 'number'", limit=300)
    page.keyboard.press("Control+a")
    page.keyboard.type("5")
    tab_to(page, "el => el.id === 'replay-trial'", limit=300)
    expect(page.locator("#replay-trial")).to_have_text("Replay trial 5")
    page.keyboard.press("Enter")
    page.wait_for_url(re.compile(rf"#/replay/{rid}\?trial=5&policy=team&t=0$"))
    expect(page.locator(".tabs a[data-view='runs']")).to_have_attribute("aria-current", "page")
    page.wait_for_selector("#rp-table tbody tr")
    at_step(page, 0)
    team = episode(server, rid, 5, "team")
    assert_step_matches(page, team, 0)
    row = next(t for t in ev["trials"] if t["trial"] == 5)
    assert team["score"] == pytest.approx(row["score"], abs=1e-6)  # the replay is the evaluation's trial 5
    expect(page.locator("#rp-evalline")).to_contain_text(f"team {fmt(row['score'])}")
    expect(page.locator("#rp-sub")).to_contain_text(f"team scores {fmt(team['score'])}")

    # play, then pause: the live region says "Playing", then where it paused, and nothing on the ticks between
    page.evaluate(RECORD_ANNOUNCER)
    page.select_option("#rp-speed", "1")  # 10 s to the end: a loaded machine still pauses it midway
    page.click("#rp-play")
    expect(page.locator("#rp-play")).to_have_text("Pause")
    page.wait_for_function("Number(document.querySelector('[data-view=replay]').dataset.t) >= 3", timeout=20000)
    page.click("#rp-play")
    expect(page.locator("#rp-play")).to_have_text("Play")
    k = int(page.get_attribute('[data-view="replay"]', "data-t"))
    assert 3 <= k <= team["horizon"]
    expect(page.locator("#announcer")).to_contain_text(f"Paused. Step {k} of {team['horizon']}")
    said = page.evaluate("window.__said")
    assert said[0] == "Playing"
    steps = [s for s in said if "Step" in s]
    assert len(steps) == 1 and steps[0].startswith(f"Paused. Step {k} of {team['horizon']}: house 1 "), said
    assert_step_matches(page, team, k)

    # keys: the arrows step (from the focused play button too), Home / End go to the ends, Space plays
    page.keyboard.press("Home")
    at_step(page, 0)
    page.keyboard.press("ArrowRight")
    page.keyboard.press("ArrowRight")
    at_step(page, 2)
    expect(page.locator("#announcer")).to_have_text(re.compile(rf"^Step 2 of {team['horizon']}: house 1 "))
    page.keyboard.press("ArrowLeft")
    at_step(page, 1)
    assert_step_matches(page, team, 1)
    page.keyboard.press("End")
    at_step(page, team["horizon"])
    expect(page.locator("#rp-fwd-step")).to_be_disabled()
    page.focus("#main")
    page.keyboard.press("Space")  # at the end, play starts over from the initial state
    expect(page.locator("#rp-play")).to_have_text("Pause")
    page.keyboard.press("Space")
    expect(page.locator("#rp-play")).to_have_text("Play")

    # scrub to step 7: the picture is that step's, and the URL says so
    page.locator("#rp-scrub").fill("7")
    at_step(page, 7)
    expect(page.locator("#rp-t")).to_have_text(f"t = 7 / {team['horizon']}")
    assert page.url.endswith("t=7")
    assert_step_matches(page, team, 7)
    shot(page, "replay-light")
    shot(page, "replay-agents-light", at="#rp-agents-title")

    # another policy: the same trial from the same initial state, at the same step
    page.click("#rp-policy label:has-text('random')")
    expect(page.locator("#rp-sub")).to_contain_text("random scores")
    at_step(page, 7)
    rnd = episode(server, rid, 5, "random")
    assert rnd["steps"][0]["levels"] == team["steps"][0]["levels"]
    assert_step_matches(page, rnd, 7)
    page.focus("#main")  # a focused radio keeps the arrow keys for itself
    page.keyboard.press("Home")
    at_step(page, 0)
    assert_step_matches(page, rnd, 0)
    initial = [{"levels": lv, "agents": "not placed yet"} for lv in team["steps"][0]["levels"]]
    assert shown_step(page)["houses"] == initial

    # the shareable URL: a reload lands on the same trial, policy and step
    page.locator("#rp-scrub").fill("4")
    at_step(page, 4)
    assert page.url.endswith(f"#/replay/{rid}?trial=5&policy=random&t=4")
    page.reload()
    page.wait_for_selector("#rp-table tbody tr")
    at_step(page, 4)
    expect(page.locator("#rp-policy input[value='random']")).to_be_checked()
    expect(page.locator("#rp-trial")).to_have_value("5")
    assert_step_matches(page, rnd, 4)

    # the dark theme repaints the belief cells; a trial out of range is refused at the field, nothing fetched
    light_cell = page.evaluate("getComputedStyle(document.querySelector('td.rp-p')).backgroundColor")
    page.click("#theme-toggle")
    expect(page.locator("html")).to_have_attribute("data-theme", "dark")
    page.wait_for_function(f"getComputedStyle(document.querySelector('td.rp-p')).backgroundColor !== {light_cell!r}")
    shot(page, "replay-dark")
    shot(page, "replay-agents-dark", at="#rp-agents-title")
    page.fill("#rp-trial", str(ev["protocol"]["trials"]))
    page.keyboard.press("Enter")
    expect(page.locator("#rp-trial-error")).to_have_text(f"must be an integer in 0..{ev['protocol']['trials'] - 1}")
    expect(page.locator("#rp-trial")).to_have_attribute("aria-invalid", "true")
    at_step(page, 4)

    # and back to the run
    page.click("#rp-back")
    page.wait_for_url(re.compile(rf"#/run/{rid}$"))
    page.wait_for_selector("#replay-picker")


def test_replay_from_a_histogram_bar_click(page, server, trained):
    rid = trained[0]
    ev = server.get(f"/api/runs/{rid}/evaluation")
    page.goto(f"{page.base}/#/run/{rid}")
    page.wait_for_selector("#eval-hist .main-svg", timeout=30000)
    page.wait_for_selector("#replay-picker")
    page.wait_for_timeout(300)  # plotly's transitions
    # the team's tallest bar (drawn last, on top): its centre on screen and the trials of its bin
    bar = page.evaluate("""() => { const gd = document.querySelector('#eval-hist');
      const traces = [...gd.querySelectorAll('.barlayer .trace')];
      const pts = [...traces[traces.length - 1].querySelectorAll('.point')];
      let best = null, bh = -1;
      for (const p of pts) { const r = p.getBoundingClientRect(); if (r.height > bh) { bh = r.height; best = p; } }
      const r = best.getBoundingClientRect();
      return { x: r.x + r.width / 2, y: r.y + r.height / 2, pts: best.__data__.pts }; }""")
    page.mouse.move(bar["x"], bar["y"])
    page.mouse.click(bar["x"], bar["y"])
    page.wait_for_url(re.compile(rf"#/replay/{rid}\?trial=\d+&policy=team&t=0$"), timeout=10000)
    trial = int(re.search(r"trial=(\d+)", page.url).group(1))
    assert trial == min(ev["trials"][i]["trial"] for i in bar["pts"])  # the bin's first trial
    page.wait_for_selector("#rp-table tbody tr")
    assert_step_matches(page, episode(server, rid, trial, "team"), 0)
    expect(page.locator("#rp-trial")).to_have_value(str(trial))


def test_replay_learns_the_trial_count_without_every_trial_row(page, server, trained):
    """The replay reads GET /api/runs/{id}/evaluation?trial=N (that trial's rows; the count is protocol.trials),
    never the whole evaluation; another trial asks for that trial's rows, and its line says its scores."""
    rid = trained[0]
    ev = server.get(f"/api/runs/{rid}/evaluation")
    n = ev["protocol"]["trials"]
    asked = []
    page.on("request", lambda req: asked.append(req.url) if re.search(r"/api/runs/\d+/evaluation", req.url) else None)
    page.goto(f"{page.base}/#/replay/{rid}?trial=2&policy=team&t=0")
    page.wait_for_selector("#rp-table tbody tr")
    expect(page.locator("label[for=rp-trial]")).to_have_text(f"Trial (0–{n - 1})")
    row = ev["trials"][2]
    line = page.locator("#rp-evalline")
    expect(line).to_contain_text(f"Trial 2 in the evaluation (#{ev['eval_id']}): team {fmt(row['score'])}")
    for k, rows in ev["baseline_trials"].items():
        expect(line).to_contain_text(f"{k} {fmt(rows[2]['score'])}")
    page.fill("#rp-trial", str(n - 1))
    page.keyboard.press("Enter")
    last = ev["trials"][n - 1]
    expect(line).to_contain_text(f"Trial {n - 1} in the evaluation (#{ev['eval_id']}): team {fmt(last['score'])}")
    assert asked and all(re.search(r"/evaluation\?trial=\d+", u) for u in asked), asked
    assert any(f"trial={n - 1}" in u for u in asked)
