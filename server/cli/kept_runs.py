"""`htlab reproduce`'s finished runs, kept in its --out directory as they finish (OUT/runs/), so that a run cut off
by a crash, Ctrl-C or a machine restart resumes: the same command again trains only the runs that are missing.

A run is kept under a key of everything its numbers depend on: its label, TrainConfig, evaluation protocol,
which baselines play beside it, and the code version. A changed command or a new commit never reuses a stale
result. Runs are stacking-invariant (core.experiments.pipeline), so a plan of only the missing runs gives, for
each, the numbers the whole plan would have (tests/server/test_kept_runs.py).

What is kept is whatever the executor hands back: after every piece on local worker processes, after every
plan in one process or on Ray. A file that cannot be read (cut off mid-write, or from another torch) is
trained again, not trusted.
"""

from __future__ import annotations

import hashlib
import json
import os
import pickle
from dataclasses import replace
from pathlib import Path

from core.experiments import pipeline
from core.spec.specs import to_dict

DIR = "runs"  # under --out


class KeptRuns:
    def __init__(self, out: Path, version: str):
        self.root = Path(out) / DIR
        self.version = version
        self._keys: dict[tuple[str, str], str] = {}  # (plan, label) -> key
        self.saved = 0  # runs written by this try

    def key(self, plan: pipeline.Plan, g: pipeline.Group, k: int) -> str:
        what = {"label": g.labels[k], "config": to_dict(g.configs[k]), "baselines": g.with_baselines[k],
                "shown": None if plan.baselines is None else list(plan.baselines),
                "eval": None if g.eval is None else to_dict(g.eval), "code": self.version}
        return hashlib.sha256(json.dumps(what, sort_keys=True, default=str).encode()).hexdigest()[:32]

    def split(self, plan: pipeline.Plan) -> tuple[dict[str, dict], pipeline.Plan | None]:
        """The plan's runs kept from an earlier try ({label: result}) and the plan of the rest (None when
        every run is kept)."""
        kept: dict[str, dict] = {}
        groups = []
        for g in plan.groups:
            todo = []
            for k, label in enumerate(g.labels):
                key = self._keys[(plan.name, label)] = self.key(plan, g, k)
                got = self._read(key)
                if got is None:
                    todo.append(k)
                else:
                    kept[label] = got
            if todo:
                groups.append(_subgroup(g, todo))
        if not groups:
            return kept, None
        order = tuple(lab for lab in plan.order if lab not in kept)
        return kept, replace(plan, groups=groups, order=order)

    def keep(self, plan_name: str, results: dict[str, dict]) -> None:
        """Write each run of `results` (labels of a plan `split` has seen), atomically."""
        self.root.mkdir(parents=True, exist_ok=True)
        for label, r in results.items():
            path = self.root / f"{self._keys[(plan_name, label)]}.pkl"
            tmp = path.with_suffix(f".tmp{os.getpid()}")
            tmp.write_bytes(pickle.dumps(r, protocol=pickle.HIGHEST_PROTOCOL))
            tmp.replace(path)
            self.saved += 1

    def _read(self, key: str) -> dict | None:
        path = self.root / f"{key}.pkl"
        if not path.exists():
            return None
        try:
            return pickle.loads(path.read_bytes())  # our own files, in the user's own --out directory
        except Exception:  # noqa: BLE001 - unreadable: train it again
            return None


def _subgroup(g: pipeline.Group, idx: list[int]) -> pipeline.Group:
    def pick(xs):
        return [xs[i] for i in idx]

    return pipeline.Group(pick(g.labels), pick(g.variants), pick(g.seeds), pick(g.configs), g.eval,
                          pick(g.with_baselines))
