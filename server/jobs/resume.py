"""A stacked group's Trainer from its runs' checkpoints, or the reason it has to start again.

A checkpoint the group cannot use is never a silent restart: `resume` returns the reason, and the caller
records "restarted from episode 0: <reason>" on the job (units.train_unit). Only what a torn or foreign
checkpoint raises is caught, each where it can happen:

* a torn `config.json` (a crash mid-write of an older htlab, a disk that lost a block): ValueError from
  json, or a document without the fields a checkpoint has;
* a foreign one: another run's (`run_id` in its metadata), or another config (anything but the episode
  budget differs: a deleted database's leftover directory, an edited file);
* a torn `state.pt`: what torch.load raises on a file it cannot read (RuntimeError from its zip
  reader, EOFError, UnpicklingError);
* a state that does not fit the run (another code version's layout): KeyError / TypeError /
  ValueError / RuntimeError from Trainer.load_run_state, which only indexes and copies into tensors
  that the config sized.

Everything else (a disk error, memory, a bug) propagates: the job is then requeued or failed by
server/executors/outcome.py with its own error, never restarted silently.
"""

from __future__ import annotations

import json
import pickle
from pathlib import Path

from core.learning import checkpoint
from core.learning.config import TrainConfig, config_from_dict
from core.learning.learner import make_trainer
from core.learning.trainer import Trainer

from .context import one_line

TORN_STATE = (RuntimeError, EOFError, pickle.UnpicklingError)  # torch.load of a file it cannot read
UNFIT_STATE = (KeyError, TypeError, ValueError, RuntimeError, IndexError)  # load_run_state of another layout


class Unusable(Exception):  # noqa: N818 - a reason, not an error: the group starts again from episode 0
    pass


def _budgetless(d: dict) -> dict:
    return {k: v for k, v in d.items() if k != "episodes"}


def _doc(d: Path, run_id: int, cfg: TrainConfig) -> dict:
    """The checkpoint's config.json, checked to be this run's and this config's."""
    try:
        doc = json.loads((d / checkpoint.CONFIG).read_text())
    except (ValueError, UnicodeDecodeError) as e:  # JSONDecodeError is a ValueError
        raise Unusable(f"run {run_id}: {checkpoint.CONFIG} is torn ({one_line(e)})") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("config"), dict) \
            or not isinstance(doc.get("episodes_done"), int):
        raise Unusable(f"run {run_id}: {checkpoint.CONFIG} is not a checkpoint's (no config or episodes_done)")
    if doc.get("run_id") not in (None, run_id):
        raise Unusable(f"run {run_id}: the checkpoint in its directory is run {doc['run_id']}'s")
    try:  # read with this code, so a field an older htlab did not write compares as its default
        theirs = config_from_dict(doc["config"]).to_dict()
    except (ValueError, KeyError, TypeError) as e:  # SpecError is a ValueError
        raise Unusable(f"run {run_id}: the checkpoint's config cannot be read ({one_line(e)})") from None
    saved, mine = _budgetless(theirs), _budgetless(cfg.to_dict())
    if saved != mine:
        field = next(k for k in sorted(set(saved) | set(mine), key=str) if saved.get(k) != mine.get(k))
        raise Unusable(f"run {run_id}: the checkpoint is of another config ({field} differs)")
    return doc


def resume(dirs: list[Path], run_ids: list[int], configs: list[TrainConfig],
           saved: list[int | None] | None = None) -> tuple[Trainer | None, str | None]:
    """(the group's Trainer continued from its checkpoints, None), or (None, why it starts again), or
    (None, None) for a fresh start: no run has a checkpoint and none had one (`saved`: each run's
    checkpoint episode as the database has it)."""
    saved = saved or [None] * len(dirs)
    have = [checkpoint.has_checkpoint(d) for d in dirs]
    try:
        if not any(have):
            lost = [(rid, ep) for rid, ep in zip(run_ids, saved, strict=True) if ep]
            if lost:
                raise Unusable(f"the checkpoint of run {lost[0][0]} (episode {lost[0][1]}) is missing")
            return None, None
        if not all(have):
            rid = next(r for r, h in zip(run_ids, have, strict=True) if not h)
            raise Unusable(f"run {rid} of the stacked group has no checkpoint")
        docs = [_doc(d, rid, c) for d, rid, c in zip(dirs, run_ids, configs, strict=True)]
        eps = sorted({doc["episodes_done"] for doc in docs})
        if len(eps) > 1:
            raise Unusable(f"the checkpoints of the stacked group are at different episodes "
                           f"({', '.join(map(str, eps))})")
        trainer = make_trainer(configs)
        for k, (d, rid) in enumerate(zip(dirs, run_ids, strict=True)):
            try:
                st = checkpoint.load_state(d)
            except TORN_STATE as e:
                raise Unusable(f"run {rid}: {checkpoint.STATE} cannot be read ({one_line(e)})") from None
            try:
                trainer.load_run_state(k, st)
            except UNFIT_STATE as e:
                raise Unusable(f"run {rid}: {checkpoint.STATE} does not fit the run ({one_line(e)})") from None
        return trainer, None
    except Unusable as e:
        return None, str(e)
