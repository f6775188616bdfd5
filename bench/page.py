"""`htlab bench --html FILE`: one self-contained page of the bench's curves (plotly.js from the
installed package, inlined as server/report.py does, so the page loads nothing from elsewhere)."""

from __future__ import annotations

import html
import json

import plotly.graph_objects as go
from plotly.offline import get_plotlyjs

PALETTE = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b"]


def _stacking(st: dict) -> list[go.Figure]:
    pts = st["points"]
    teams = [p["teams"] for p in pts]
    cost = go.Figure()
    cost.add_trace(go.Scatter(x=teams, y=[p["vs_one"] for p in pts], mode="lines+markers",
                              name="stacked / one team"))
    cost.add_trace(go.Scatter(x=teams, y=teams, mode="lines", line={"dash": "dot", "color": "gray"},
                              name="separate runs (= teams)"))
    cost.update_layout(title=f"Stacking: round time relative to one team ({st['scenario']}, {st['agents']} agents)",
                       xaxis={"title": "stacked teams", "type": "log"}, yaxis={"title": "x one team", "type": "log"})
    per = go.Figure(go.Scatter(x=teams, y=[1000 * p["per_team_s"] for p in pts], mode="lines+markers",
                               name="per team"))
    per.update_layout(title="Stacking: cost per team of one training round (8 episodes each)",
                      xaxis={"title": "stacked teams", "type": "log"},
                      yaxis={"title": "ms per team", "rangemode": "tozero"})
    mem = go.Figure()
    mem.add_trace(go.Scatter(x=teams, y=[p["peak_rss_mib"] for p in pts], mode="lines+markers", name="peak RSS added"))
    mem.add_trace(go.Scatter(x=teams, y=[p["allocated_mib"] for p in pts], mode="lines+markers",
                             name="tensors allocated (replay, networks, Adam)"))
    mem.update_layout(title="Stacking: memory", xaxis={"title": "stacked teams", "type": "log"},
                      yaxis={"title": "MiB", "type": "log"})
    return [cost, per, mem]


def _scaling(sc: dict) -> list[go.Figure]:
    figs = []
    for key, label in (("rollout", f"rollout agent-steps/s (batch {sc['batch']})"),
                       ("training", "training transitions/s (one team, 8 episodes)")):
        fig = go.Figure()
        for i, n in enumerate(sc["agents"]):
            cells = [c for c in sc["cells"] if c["agents"] == n]
            fig.add_trace(go.Scatter(x=[c["houses"] for c in cells], y=[c[key] for c in cells], mode="lines+markers",
                                     name=f"{n} agents", line={"color": PALETTE[i % len(PALETTE)]}))
        fig.update_layout(title=f"Scaling: {label}", xaxis={"title": "houses"},
                          yaxis={"title": key, "rangemode": "tozero"})
        figs.append(fig)
    return figs


def _potential(pot: dict) -> go.Figure:
    names = list(pot)
    fig = go.Figure([go.Bar(x=names, y=[pot[k]["seconds"] for k in names], name="wall"),
                     go.Bar(x=names, y=[pot[k]["cpu_seconds"] for k in names], name="CPU")])
    fig.update_layout(title="Potential (exact optimum): seconds by houses x agents", barmode="group",
                      yaxis={"title": "s", "type": "log"})
    return fig


def page(result: dict) -> str:
    figs = _stacking(result["stacking"]) + _scaling(result["scaling"]) + [_potential(result["potential"])]
    parts = []
    for fig in figs:
        fig.update_layout(template="plotly_white", height=400, margin={"t": 60})
        parts.append(fig.to_html(full_html=False, include_plotlyjs=False, default_width="100%"))
    m = result["machine"]
    head = (f"htlab bench ({m['bench_size']}) on {m['processor']}, {m['cpu_count']} CPUs, {m['platform']}; "
            f"torch {m['torch']} on {m['torch_threads']} thread(s)")
    raw = html.escape(json.dumps({k: result[k] for k in ("stacking", "scaling")}, indent=1))
    return (f"<!doctype html><html><head><meta charset='utf-8'><title>htlab bench</title>"
            f"<script>{get_plotlyjs()}</script></head><body style='font-family:sans-serif;max-width:60em;margin:auto'>"
            f"<h1>htlab bench</h1><p>{html.escape(head)}</p>{''.join(parts)}"
            f"<details><summary>figures (JSON)</summary><pre>{raw}</pre></details></body></html>\n")


def write(result: dict, path: str) -> None:
    with open(path, "w", encoding="utf-8") as f:
        f.write(page(result))
