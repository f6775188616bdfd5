"""A database deleted without its data dir must not hand its checkpoints to new runs."""

from core.experiments.configs import build_config
from core.learning import checkpoint
from core.learning.learner import make_trainer
from server.api.schemas.jobs import TrainPresetJobCreate
from server.api.submit import submit
from server.settings import Settings
from storage import Storage


def test_new_run_ids_start_without_leftover_checkpoints(tmp_path):
    db = tmp_path / "h.sqlite"
    settings = Settings(db_path=db)
    stale = settings.run_dir(1)
    tr = make_trainer([build_config("fig4-nh1", episodes=8, horizon=5)])
    tr.run_round()
    checkpoint.save(tr, 0, stale)
    assert checkpoint.has_checkpoint(stale)
    storage = Storage(db)
    job = submit(storage, settings, TrainPresetJobCreate(kind="train", preset="fig4-nh1", episodes=8, seed=0))
    assert (job.get("run_id") or job["run_ids"][0]) == 1
    assert not checkpoint.has_checkpoint(stale)
