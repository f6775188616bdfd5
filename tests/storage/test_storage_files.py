"""storage/files.py: where a run's files live, deleting them, shipping them as bytes."""

from storage.files import RunFiles, remove_tree


def test_dir_layout_and_delete(tmp_path):
    f = RunFiles(tmp_path)
    assert f.dir(7) == tmp_path / "runs" / "7"
    assert f.dirs([1, 2]) == {1: str(tmp_path / "runs" / "1"), 2: str(tmp_path / "runs" / "2")}
    f.write(7, {"a": b"x", "b": b"yz"})
    f.write(8, {"a": b"q"})
    assert f.has(7, ["a", "b"]) and not f.has(8, ["a", "b"])
    assert f.read(7, ["b", "a"]) == {"b": b"yz", "a": b"x"}
    assert not list(f.dir(7).glob("*.tmp"))
    f.delete(7)
    assert not f.dir(7).exists() and f.dir(8).is_dir()
    f.delete(7)  # twice is fine
    f.delete_all([8, 9])
    assert not f.dir(8).exists()


def test_flat_root_and_remove_tree(tmp_path):
    f = RunFiles(tmp_path / "scratch", flat=True)
    assert f.dir(3) == tmp_path / "scratch" / "3"
    f.write(3, {"s": b"1"})
    remove_tree(tmp_path / "scratch")
    assert not (tmp_path / "scratch").exists()
    remove_tree(tmp_path / "scratch")


def test_settings_delegates_to_run_files(tmp_path):
    from server.settings import Settings

    s = Settings(db_path=tmp_path / "x.db")
    assert s.run_dir(4) == s.files.dir(4) == tmp_path / "x.db.d" / "runs" / "4"
