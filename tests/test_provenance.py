"""Results files carry their provenance, and writes are atomic."""

import json

import pytest

from lgm_lite.provenance import REQUIRED_KEYS, atomic_write_text, read_results, results_record, write_results


def test_results_record_has_every_provenance_key(tmp_path):
    path = write_results(tmp_path / "r.json", results_record({"x": 1.0}, seed=3, wall_seconds=1.5, command="cmd"))
    record = read_results(path)
    assert set(REQUIRED_KEYS) <= set(record)
    assert record["metrics"] == {"x": 1.0} and record["seed"] == 3 and record["command"] == "cmd"


def test_atomic_write_leaves_no_temporary_files(tmp_path):
    atomic_write_text(tmp_path / "a.txt", "hello")
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]


def test_read_results_rejects_missing_keys_and_bad_json(tmp_path):
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        read_results(tmp_path / "bad.json")
    (tmp_path / "short.json").write_text(json.dumps({"metrics": {}}))
    with pytest.raises(ValueError, match="lacks command"):
        read_results(tmp_path / "short.json")
    with pytest.raises(FileNotFoundError, match="does not exist"):
        read_results(tmp_path / "missing.json")


def test_committed_results_files_are_complete():
    from lgm_lite.provenance import RESULTS_DIR

    files = sorted(RESULTS_DIR.glob("*.json"))
    assert files, "data/results holds no results files"
    for path in files:
        read_results(path)


def test_idle_cores_is_between_one_and_the_usable_cores_and_obeys_lgm_threads(monkeypatch):
    import pytest

    from lgm_lite.provenance import idle_cores, usable_cores

    monkeypatch.delenv("LGM_THREADS", raising=False)
    assert 1 <= idle_cores() <= usable_cores()
    monkeypatch.setattr("os.getloadavg", lambda: (50.0, 50.0, 50.0))
    assert idle_cores() == 1  # a machine busy with others: one thread
    monkeypatch.setattr("os.getloadavg", lambda: (0.0, 0.0, 0.0))
    assert idle_cores() == usable_cores()
    monkeypatch.setenv("LGM_THREADS", "3")
    assert idle_cores() == 3
    monkeypatch.setenv("LGM_THREADS", "two")
    with pytest.raises(ValueError, match="LGM_THREADS='two' is not a thread count"):
        idle_cores()
