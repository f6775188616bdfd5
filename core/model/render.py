"""One step of an episode as text: the picture of the replay view (`render_mode="ansi"` of the
PettingZoo env, `htlab` replays). It reads a step as core.evaluation.replay records it."""

from __future__ import annotations

import numpy as np

DEMAND_NAMES = ("fire", "rescue")


def ansi_frame(step: dict, houses: int, demands: int, agents: int) -> str:
    """One step as text: a line per house with its true levels, the agents at it, and what each
    agent believes of it (its most likely level per demand, and P(level 0) of every demand)."""
    head = f"t={step['t']}"
    if step["rewards"]:
        head += f"  system reward={step['rewards']['system']:.3f}"
    lines = [head + ("  complete" if step["complete"] else "")]
    beliefs = np.asarray(step["beliefs"])  # [n, p, D, L]
    for h in range(houses):
        lv = " ".join(f"{DEMAND_NAMES[d]}={step['levels'][h][d]}" for d in range(demands))
        here = [str(i) for i in range(agents) if step["positions"] is not None and step["positions"][i] == h]
        lines.append(f"  house {h}: {lv}  agents: {','.join(here) or '-'}")
        for i in range(agents):
            b = beliefs[i, h]
            mode = " ".join(f"{DEMAND_NAMES[d]}~{int(b[d].argmax())}" for d in range(demands))
            p0 = "/".join(f"{b[d, 0]:.2f}" for d in range(demands))
            lines.append(f"    agent {i} believes {mode}  P(0)={p0}")
    return "\n".join(lines) + "\n"
