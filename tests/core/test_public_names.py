"""The names users import keep working after core/ became subpackages: on `core` itself (loaded on first
use) and under the modules that held them before (the very same objects, not copies)."""

from __future__ import annotations

import subprocess
import sys

import pytest


def test_core_exposes_the_public_names():
    import core
    from core.model.pettingzoo_env import HTParallelEnv
    from core.spec import presets, specs

    assert core.HTParallelEnv is HTParallelEnv
    assert core.PRESETS is presets.PRESETS and core.get_preset is presets.get_preset
    assert core.TeamSpec is specs.TeamSpec and core.ScenarioSpec is specs.ScenarioSpec
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        core.nope  # noqa: B018


@pytest.mark.parametrize(("old", "new", "name"), [
    ("core.specs", "core.spec.specs", "TeamSpec"),
    ("core.presets", "core.spec.presets", "PRESETS"),
    ("core.pettingzoo_env", "core.model.pettingzoo_env", "HTParallelEnv"),
])
def test_the_old_modules_still_import_the_same_objects(old, new, name):
    # a fresh interpreter: the alias must work as a first import, not only after the new module loaded
    code = (f"import importlib; o = importlib.import_module({old!r}); n = importlib.import_module({new!r}); "
            f"assert getattr(o, {name!r}) is getattr(n, {name!r}); print('ok')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr
    code = f"from {old} import {name}; from {new} import {name} as b; assert {name} is b"
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0


def test_the_pettingzoo_env_runs_from_the_old_import():
    from core.pettingzoo_env import HTParallelEnv
    from core.presets import get_preset

    cfg = get_preset("fig4-nh1")
    env = HTParallelEnv(cfg.scenario, cfg.team, seed=0)
    obs, _ = env.reset()
    assert len(obs) == cfg.team.n and all(v.shape == (cfg.scenario.houses * 2 * 5,) for v in obs.values())
