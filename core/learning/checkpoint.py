"""A trained run on disk: `config.json` (the full TrainConfig plus metadata) and
`state.pt` (every agent's online and target weights, Adam state, replay memory,
counters and curve). Loading it resumes training exactly where it stopped;
`load_team` gives just the networks for evaluation."""

from __future__ import annotations

import json
import os
from pathlib import Path

import torch

from core.learning.config import TrainConfig, config_from_dict
from core.learning.inputs import make_net
from core.learning.learner import make_trainer
from core.learning.qnet import StackedMLP
from core.learning.trainer import Trainer

CONFIG, STATE = "config.json", "state.pt"


def save(trainer: Trainer, k: int, directory: str | os.PathLike, meta: dict | None = None) -> Path:
    """Write run k of the trainer to `directory`, atomically (a crash never leaves half a checkpoint)."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    cfg = trainer.configs[k]
    doc = {"config": cfg.to_dict(), "episodes_done": min(trainer.episodes_done, cfg.episodes),
           "finished": trainer.finished, **(meta or {})}
    tmp = d / (STATE + ".tmp")
    torch.save(trainer.run_state(k), tmp)
    os.replace(tmp, d / STATE)
    tmpc = d / (CONFIG + ".tmp")
    tmpc.write_text(json.dumps(doc, indent=2))
    os.replace(tmpc, d / CONFIG)
    return d


def read_config(directory: str | os.PathLike) -> tuple[TrainConfig, dict]:
    doc = json.loads((Path(directory) / CONFIG).read_text())
    return config_from_dict(doc["config"]), doc


def has_checkpoint(directory: str | os.PathLike) -> bool:
    d = Path(directory)
    return (d / CONFIG).is_file() and (d / STATE).is_file()


def load_state(directory: str | os.PathLike) -> dict:
    return torch.load(Path(directory) / STATE, weights_only=False)


def resume(directories: list[str | os.PathLike], configs: list[TrainConfig] | None = None) -> Trainer:
    """A Trainer over the runs in `directories`, continued from their saved state.
    `configs` may extend the episode budget; otherwise the saved configs are used."""
    configs = configs or [read_config(d)[0] for d in directories]
    trainer = make_trainer(configs)
    for k, d in enumerate(directories):
        trainer.load_run_state(k, load_state(d))
    return trainer


def load_team(directory: str | os.PathLike) -> tuple[TrainConfig, StackedMLP]:
    """The run's config and its agents' online networks (n groups)."""
    cfg, _ = read_config(directory)
    st = load_state(directory)
    net = make_net(cfg.learner, cfg.scenario, cfg.team.n, cfg.team.n)  # knows the inputs it reads
    with torch.no_grad():
        for p, v in zip(net.parameters(), st["online"], strict=True):
            p.copy_(v)
    return cfg, net
