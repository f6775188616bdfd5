"""The reproduction report: results.json, report.md and one self-contained report.html
(plotly.js from the installed package, inlined, so it opens offline)."""

from __future__ import annotations

import html
import json
from pathlib import Path

import plotly.graph_objects as go
from plotly.offline import get_plotlyjs
from plotly.subplots import make_subplots

from core.potential.planner import KNOWS as PLANNER_KNOWS

SHOWN = ("stay", "random", "optimum", "planner")  # the baselines beside every study's variants
PALETTE = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf"]


def _rgba(hex_color: str, alpha: float) -> str:
    h = hex_color.lstrip("#")
    return f"rgba({int(h[0:2], 16)},{int(h[2:4], 16)},{int(h[4:6], 16)},{alpha})"


def _band(fig, x, mean, std, name, color, row=None, col=None, showlegend=True, dash=None):
    upper = [m + s for m, s in zip(mean, std, strict=True)]
    lower = [m - s for m, s in zip(mean, std, strict=True)]
    kw = {"row": row, "col": col} if row else {}
    fig.add_trace(go.Scatter(x=list(x) + list(x)[::-1], y=upper + lower[::-1], fill="toself",
                             fillcolor=_rgba(color, 0.15), line={"width": 0}, hoverinfo="skip",
                             showlegend=False, legendgroup=name), **kw)
    fig.add_trace(go.Scatter(x=x, y=mean, name=name, line={"color": color, "dash": dash}, legendgroup=name,
                             showlegend=showlegend), **kw)


def curves_figure(study: dict, key: str = "system_score", title: str = "") -> go.Figure:
    fig = go.Figure()
    for i, v in enumerate(study["variants"]):
        c = v["curve"][key]
        _band(fig, c["episode"], c["mean"], c["std"], v["label"], PALETTE[i % len(PALETTE)])
    fig.update_layout(title=title or f"{study['figure']}: learning curves ({key.replace('_', ' ')}, rolling 20, "
                      "mean ± std across seeds)", xaxis_title="episode", yaxis_title=key.replace("_", " "))
    return fig


def histogram_figure(study: dict) -> go.Figure:
    fig = go.Figure()
    for i, v in enumerate(study["variants"]):
        h = v["histogram"]
        mids = [(a + b) / 2 for a, b in zip(h["edges"][:-1], h["edges"][1:], strict=True)]
        fig.add_trace(go.Bar(x=mids, y=h["counts"], name=v["label"], opacity=0.55,
                             marker_color=PALETTE[i % len(PALETTE)]))
    fig.update_layout(barmode="overlay", title=f"{study['figure']}: evaluation scores ({study['trials']} trials "
                      f"x {study['seeds']} seeds)", xaxis_title="discounted score", yaxis_title="trials")
    return fig


def sweep_figure(study: dict, metric: str = "mean") -> go.Figure:
    xs = [str(v["x"]) for v in study["variants"]]
    if metric == "failure_rate":
        y = [v["failure_rate"] for v in study["variants"]]
        lo = [v["failure_rate"] - v["failure_ci95"][0] for v in study["variants"]]
        hi = [v["failure_ci95"][1] - v["failure_rate"] for v in study["variants"]]
        label = "failure rate"
    else:
        y = [v["mean"] for v in study["variants"]]
        lo = [v["mean"] - v["ci95"][0] for v in study["variants"]]
        hi = [v["ci95"][1] - v["mean"] for v in study["variants"]]
        label = "mean score"
    fig = go.Figure(go.Bar(x=xs, y=y, error_y={"type": "data", "array": hi, "arrayminus": lo},
                           marker_color=PALETTE[0], name=f"learned team: {label}"))
    key = "failure_rate" if metric == "failure_rate" else "mean"
    for i, b in enumerate(SHOWN):
        ys = [v.get("baselines", {}).get(b, {}).get(key) for v in study["variants"]]
        if any(y is not None for y in ys):
            fig.add_trace(go.Scatter(x=xs, y=ys, mode="markers", name=f"baseline: {b}",
                                     marker={"symbol": "line-ew-open", "size": 28, "line": {"width": 3},
                                             "color": PALETTE[i + 1]}))
    fig.update_layout(title=f"{study['figure']}: {label} with 95% CI", xaxis_title=study["x_label"],
                      yaxis_title=label, xaxis_type="category")
    return fig


def std_figure(study: dict) -> go.Figure:
    xs = [str(v["x"]) for v in study["variants"]]
    fig = make_subplots(rows=1, cols=2, subplot_titles=("cumulative discounted score", "first completion step"))
    fig.add_trace(go.Scatter(x=xs, y=[v["mean"] for v in study["variants"]], mode="markers+lines",
                             error_y={"type": "data", "array": [v["std"] for v in study["variants"]]},
                             name="score mean ± std"), row=1, col=1)
    fig.add_trace(go.Scatter(x=xs, y=[v["completion_step_mean"] for v in study["variants"]], mode="markers+lines",
                             error_y={"type": "data", "array": [v["completion_step_std"] or 0
                                                               for v in study["variants"]]},
                             name="completion step mean ± std"), row=1, col=2)
    fig.update_xaxes(type="category", title_text=study["x_label"])
    fig.update_layout(title=f"{study['figure']}: mean ± std over evaluation trials")
    return fig


def belief_vs_system_figure(study: dict) -> go.Figure:
    vs = study["variants"]
    fig = make_subplots(rows=1, cols=len(vs), subplot_titles=[f"u {v['label']}" for v in vs], shared_yaxes=True)
    for i, v in enumerate(vs):
        for key, color, name in (("belief_reward", "#1f77b4", "agent belief reward"),
                                 ("system_score", "#2ca02c", "system reward")):
            c = v["curve"][key]
            _band(fig, c["episode"], c["mean"], c["std"], name, color, row=1, col=i + 1, showlegend=(i == 0))
    fig.update_layout(title=f"{study['figure']}: belief reward beside the system reward in training")
    return fig


def figures_for(name: str, study: dict) -> list[go.Figure]:
    if name in ("fig4a", "fig4b"):
        return [curves_figure(study), curves_figure(study, "belief_reward"), histogram_figure(study),
                sweep_figure(study)]
    if name in ("fig5a", "fig5b"):
        return [sweep_figure(study), histogram_figure(study)]
    if name == "fig6":
        return [std_figure(study), sweep_figure(study)]
    if name == "fig7":
        return [belief_vs_system_figure(study)]
    if name == "fig8":
        return [sweep_figure(study, "failure_rate"), sweep_figure(study)]
    return []


def _fmt(x, digits=3):
    return "-" if x is None else f"{x:.{digits}f}"


def claim_rows(claims: list[dict]) -> list[tuple[str, str, str, str, str]]:
    """(id, statement, verdict, point estimates agree, note); a results.json from before the three-valued
    verdict shows its yes/no as the verdict."""
    return [(c["id"], c["statement"], c.get("verdict") or ("agrees" if c["agrees"] else "contradicts"),
             "yes" if c["agrees"] else "no", c["note"] + seed_subsets(c)) for c in claims]


def seed_subsets(c: dict) -> str:
    """Whether the verdict holds with each seed left out in turn (core.studies.claims.leave_one_seed_out)."""
    if c.get("stable") is None:
        return ""
    if c["stable"]:
        return " Holds with any one seed left out."
    moved = [f"without seed {s}: {v}" for s, v in c["without_seed"].items() if v != c.get("verdict")]
    return " At the edge: " + "; ".join(moved) + "."


def run_lines(meta: dict) -> list[str]:
    """The load the (shared) machine was under, and the parts of a merged run, one line each."""
    def load(m: dict) -> str:
        ld = m.get("load")
        return "" if not ld else f"; load average {ld['start'][0]:.1f} at the start, {ld['end'][0]:.1f} at the end"

    if meta.get("parts"):
        return ["Run as parts side by side (`--merge`), wall time from the first start to the last end:", ""] + [
            f"- {', '.join(m['studies'])} under `{m.get('variant', 'default')}`: {m['elapsed_s']:.0f} s, code "
            f"{m['code_version']}{load(m)}" for m in meta["parts"]] + [""]
    return [f"Load{load(meta)[6:]}.", ""] if meta.get("load") else []


def reference_line(s: dict) -> str | None:
    """Can the study's question be asked: its reference's completion rates against the criterion."""
    ref = s.get("reference")
    if not ref:
        return None
    tr, ev = ref["train"], ref["eval"]
    what = "" if ev["policy"] == "optimum" else ", heuristic, no bound"
    return (f"Reference ({ev['policy']}: a centralised full-information policy{what}"
            f"; team {ref['variant']}): completes {tr['completion_rate']:.1%} of trials in training and "
            f"{ev['completion_rate']:.1%} in evaluation (criterion >= {ref['criterion']:.0%}: "
            f"{'met' if ref['meets'] else 'NOT met'}); score {tr['score']:.3f} / {ev['score']:.3f}.")


def robustness_rows(rob: dict) -> tuple[list[str], list[list[str]]]:
    """(header, rows): one row per claim, its verdict under every variant ("=" marks a variant that left
    the study's runs unchanged), then the lowest reference completion rate per variant over the studies."""
    names = rob["variants"]
    rows = []
    for c in rob["claims"]:
        per = rob["studies"].get(c.get("study"), {})
        same = {v: bool(per.get(v, {}).get("same_runs_as")) for v in names}
        rows.append([c["id"]] + [c["verdicts"][v] + (" (=)" if same[v] else "") for v in names])
    worst = []
    for v in names:
        refs = [per[v]["reference"] for per in rob["studies"].values() if per.get(v, {}).get("reference")]
        lo = min((min(r["train"], r["eval"]) for r in refs), default=None)
        worst.append("-" if lo is None else f"{lo:.0%}" + ("" if all(r["meets"] for r in refs) else " (below 80%)"))
    rows.append(["reference completion, lowest"] + worst)
    return ["claim", *names], rows


ROBUST_NOTE = ("Each claim's verdict under each modelling variant (core/studies/variants.py, core/spec/variants.py); "
               "(=): the variant changes nothing this claim's study uses, so its runs are the default's. The last "
               "row: the lowest completion rate of the reference over the studies (training or evaluation). "
               "Defaults are not chosen by this table.")

VERDICT_NOTE = ("*verdict*: agrees / contradicts when the deciding comparison's 95% CIs are separated, else "
                "inconclusive; *estimates*: whether the point estimates alone agree.")


def markdown(results: dict) -> str:
    meta = results["meta"]
    lines = [
        "# htlab reproduction report", "",
        f"Mode: {'quick' if meta['quick'] else 'full'}; learner {meta.get('learner', 'paper')}; "
        f"code {meta['code_version']}; {meta['elapsed_s']:.0f} s on {meta['machine']}.", "",
        *run_lines(meta),
        "## Claims", "", "| id | paper's claim | verdict | estimates | our measurement |", "|---|---|---|---|---|",
    ]
    for cid, st, verdict, ok, note in claim_rows(results["claims"]):
        lines.append(f"| {cid} | {st} | **{verdict}** | {ok} | {note} |")
    lines += ["", VERDICT_NOTE]
    rob = results.get("robustness")
    if rob:
        head, rows = robustness_rows(rob)
        lines += ["", "## Robustness: every claim under every modelling variant", "",
                  "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        lines += ["| " + " | ".join(r) + " |" for r in rows]
        lines += ["", ROBUST_NOTE, ""] + [f"- `{v}`: {d}" for v, d in rob["descriptions"].items()]
    for name, s in results["studies"].items():
        lines += ["", f"## {s['figure']} ({name}): {s['title']}", "",
                  f"{s['episodes']} training episodes x {s['seeds']} seeds per variant; {s['trials']} evaluation "
                  f"trials per run; protocol {json.dumps(s['protocol'])}.", "",
                  f"| {s['x_label']} | mean score | 95% CI | completion-only | std | failure rate "
                  "| first completion step | of potential | of planner | "
                  + " | ".join(f"{k}: score / completion-only / failure" for k in SHOWN) + " |",
                  "|---|---|---|---|---|---|---|---|---|" + "---|" * len(SHOWN)]
        for v in s["variants"]:
            b = v.get("baselines", {})
            base = " | ".join(f"{_fmt(b[k]['mean'])} / {_fmt(b[k].get('completion_score'))} / "
                              f"{_fmt(b[k]['failure_rate'])}" if k in b else "-" for k in SHOWN)
            lines.append(f"| {v['x']} | {_fmt(v['mean'])} | [{_fmt(v['ci95'][0])}, {_fmt(v['ci95'][1])}] | "
                         f"{_fmt(v.get('completion_score'))} | {_fmt(v['std'])} | {_fmt(v['failure_rate'])} | "
                         f"{_fmt(v['completion_step_mean'], 1)} | {_fmt(v.get('potential_fraction'))} | "
                         f"{_fmt(v.get('planner_fraction'))} | {base} |")
        same = [v for v in s["variants"] if v.get("same_as")]
        if same:
            lines += [""] + [f"*{s['x_label']} = {v['x']}*: {v['note']}." for v in same]
        ref = reference_line(s)
        if ref:
            lines += ["", f"Scenario `{s.get('scenario')}`. {ref}"]
        lines += ["", "*completion-only*: the same discounted system score with `system_w = 0` (reward only with "
                  "every demand at 0), on the same trials; *mean score* gives partial credit (the scenario's "
                  "`system_w`)."]
        pots = {(v.get("potential") or {}).get("method") for v in s["variants"]} - {None}
        if pots:
            lines += ["", "*of potential*: the fraction of the way from random to the optimum on the same trials; "
                      "the optimum knows the state and is " + (" / ".join(sorted(pots))) + " (a heuristic is a "
                      "full-information policy, never a bound)."]
        plans = {(v.get("planner") or {}).get("method") for v in s["variants"]} - {None}
        if plans:
            lines += ["", "*of planner*: the fraction of the way from random to the planner on the same trials; "
                      f"the planner {PLANNER_KNOWS} (each agent alone; " + " / ".join(sorted(plans))
                      + ": QMDP on the exact optimum's Q-values, or the look-ahead heuristic from its belief)."]
    return "\n".join(lines) + "\n"


def html_report(results: dict) -> str:
    parts = []
    cls = {"agrees": "ok", "contradicts": "no", "inconclusive": "mid"}
    rows = "".join(
        f"<tr><td>{html.escape(c)}</td><td>{html.escape(s)}</td><td class='{cls.get(vd, 'mid')}'>"
        f"{html.escape(vd)}</td><td>{ok}</td><td>{html.escape(n)}</td></tr>"
        for c, s, vd, ok, n in claim_rows(results["claims"]))
    parts.append(f"<h2>Claims</h2><table><tr><th>id</th><th>paper's claim</th><th>verdict</th><th>estimates</th>"
                 f"<th>our measurement</th></tr>{rows}</table><p>{html.escape(VERDICT_NOTE.replace('*', ''))}</p>")
    rob = results.get("robustness")
    if rob:
        head, rrows = robustness_rows(rob)
        th = "".join(f"<th scope='col'>{html.escape(x)}</th>" for x in head)
        body = "".join("<tr><th scope='row'>" + html.escape(r[0]) + "</th>" + "".join(
            f"<td class='{cls.get(x.split(' ')[0], '')}'>{html.escape(x)}</td>" for x in r[1:]) + "</tr>"
            for r in rrows)
        desc = "".join(f"<li><code>{html.escape(v)}</code>: {html.escape(d)}</li>"
                       for v, d in rob["descriptions"].items())
        parts.append(f"<h2>Robustness: every claim under every modelling variant</h2><table><tr>{th}</tr>{body}"
                     f"</table><p>{html.escape(ROBUST_NOTE)}</p><ul>{desc}</ul>")
    first = True
    for name, s in results["studies"].items():
        parts.append(f"<h2>{html.escape(s['figure'])} ({name}): {html.escape(s['title'])}</h2>"
                     f"<p>{s['episodes']} episodes x {s['seeds']} seeds per variant; {s['trials']} trials per run."
                     f"</p>")
        parts += [f"<p>{html.escape(s['x_label'])} = {html.escape(str(v['x']))}: {html.escape(v['note'])}.</p>"
                  for v in s["variants"] if v.get("same_as")]
        ref = reference_line(s)
        if ref:
            parts.append(f"<p>Scenario {html.escape(str(s.get('scenario')))}. {html.escape(ref)}</p>")
        for fig in figures_for(name, s):
            fig.update_layout(template="plotly_white", height=420, margin={"t": 60})
            parts.append(fig.to_html(full_html=False, include_plotlyjs=False, default_width="100%"))
            first = False
    del first
    meta = results["meta"]
    return f"""<!doctype html><html lang="en"><head><meta charset="utf-8">
<title>htlab reproduction report</title>
<style>body{{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}}
table{{border-collapse:collapse;width:100%}}td,th{{border:1px solid #ccc;padding:6px;vertical-align:top;
text-align:left}}.ok{{color:#1a7f37;font-weight:600}}.no{{color:#b42318;font-weight:600}}
.mid{{color:#8a5a00;font-weight:600}}</style>
<script>{get_plotlyjs()}</script></head><body>
<h1>htlab reproduction report</h1>
<p>Mode: {'quick' if meta['quick'] else 'full'}; learner {html.escape(meta.get('learner', 'paper'))};
code {html.escape(meta['code_version'])};
{meta['elapsed_s']:.0f} s on {html.escape(meta['machine'])}.</p>
{''.join(parts)}
</body></html>"""


def write_report(results: dict, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(results, indent=1))
    (out / "report.md").write_text(markdown(results))
    (out / "report.html").write_text(html_report(results))
