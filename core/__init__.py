"""htlab's model and science; no web, no SQL. One subpackage per part, each layer importing only
those below it (tests/storage/test_import_cycles.py enforces it):

    spec, stats     what a scenario and a team are; statistics    (import nothing else of core)
    model           the HT Dec-POMDP, batched, and its loop reference
    potential       the exact centralised optimum and its heuristic
    learning        decentralised deep Q-learning on beliefs (Algorithm 1) and checkpoints
    evaluation      N trials beside the baselines and the potential; replays
    experiments     the pipeline, sweeps, the design search
    studies         the paper's studies, their claims and the robustness table

The names users import most are here too, loaded on first use: `HTParallelEnv`, `PRESETS`,
`get_preset`, `AgentSpec`, `TeamSpec`, `ScenarioSpec`. The modules that held them before the
subpackages (`core.specs`, `core.presets`, `core.pettingzoo_env`) still import, as the new ones.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys

_PUBLIC = {
    "HTParallelEnv": "core.model.pettingzoo_env",
    "PRESETS": "core.spec.presets",
    "SCENARIOS": "core.spec.presets",
    "get_preset": "core.spec.presets",
    "AgentSpec": "core.spec.specs",
    "TeamSpec": "core.spec.specs",
    "ScenarioSpec": "core.spec.specs",
    "SpecError": "core.spec.specs",
}
_MOVED = {
    "core.specs": "core.spec.specs",
    "core.presets": "core.spec.presets",
    "core.pettingzoo_env": "core.model.pettingzoo_env",
}


def __getattr__(name: str):
    if name in _PUBLIC:
        return getattr(importlib.import_module(_PUBLIC[name]), name)
    raise AttributeError(f"module 'core' has no attribute {name!r}")


class _Moved(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """`import core.specs` gives a module holding the very objects of core.spec.specs (its classes and
    functions, not copies), so old imports keep working and isinstance checks agree."""

    def find_spec(self, fullname, path=None, target=None):
        return importlib.util.spec_from_loader(fullname, self) if fullname in _MOVED else None

    def create_module(self, spec):
        return None  # the default module object

    def exec_module(self, module):
        target = importlib.import_module(_MOVED[module.__name__])
        module.__dict__.update({k: v for k, v in vars(target).items() if not k.startswith("__")})
        module.__doc__ = f"Moved to {target.__name__}; this name keeps old imports working."


sys.meta_path.insert(0, _Moved())  # before the editable install's finder, which knows no moved names
