"""CalibrationDB: round trip, replacement, concurrent writers, bad files."""

import multiprocessing
import sqlite3

import pytest

from calibration.db import CalibrationDB, CalibrationDBError, default_path


def entry(kn=1e9, spacing=0.05, orientation="111", kind="bulk"):
    return {"kn": kn, "ks": 0.3 * kn, "cp": 3700.0, "cs": 2280.0, "spacing": spacing,
            "orientation": orientation, "kind": kind, "rotations": True,
            "packing": "fcc", "contact": "bonded-linear"}


def _writer(args):
    path, worker, n = args
    db = CalibrationDB(path)
    for i in range(n):
        db.put(entry(kn=1e9 + i), material=f"m{worker}-{i}")
    return worker


def test_round_trip_and_replace(tmp_path):
    db = CalibrationDB(tmp_path / "cal.sqlite")
    db.put(entry(), material="C30/37", notes="first")
    db.put(entry(spacing=0.025), material="C30/37")
    got = db.get("C30/37", spacing=0.05, orientation="111", rotations=True)
    assert got["data"]["kn"] == 1e9 and got["notes"] == "first"
    db.put(entry(kn=2e9), material="C30/37", notes="second")  # same key: replaced
    assert db.get("C30/37", spacing=0.05)["data"]["kn"] == 2e9
    assert len(db.list()) == 2
    reopened = CalibrationDB(tmp_path / "cal.sqlite", create=False)
    assert reopened.get("C30/37", spacing=0.025)["data"]["kn"] == 1e9


def test_missing_entry_names_what_is_stored(tmp_path):
    db = CalibrationDB(tmp_path / "cal.sqlite")
    db.put(entry(), material="sand")
    with pytest.raises(CalibrationDBError, match="stored for this material"):
        db.get("sand", spacing=0.1)
    with pytest.raises(CalibrationDBError, match="none stored"):
        db.get("clay")


def test_concurrent_writers_lose_nothing(tmp_path):
    path = str(tmp_path / "cal.sqlite")
    CalibrationDB(path)
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(4) as pool:
        done = pool.map(_writer, [(path, w, 10) for w in range(4)])
    assert sorted(done) == [0, 1, 2, 3]
    assert len(CalibrationDB(path).list()) == 40


def test_concurrent_threads(tmp_path):
    import threading

    path = str(tmp_path / "cal.sqlite")
    threads = [threading.Thread(target=_writer, args=((path, w, 5),)) for w in range(4)]
    CalibrationDB(path)
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(CalibrationDB(path).list()) == 20


def test_corrupt_file_clear_error_and_untouched(tmp_path):
    path = tmp_path / "cal.sqlite"
    path.write_bytes(b"this is not an sqlite database" * 100)
    before = path.read_bytes()
    with pytest.raises(CalibrationDBError, match="not a readable calibration database"):
        CalibrationDB(path)
    assert path.read_bytes() == before


def test_corrupted_after_writes_keeps_earlier_bytes(tmp_path):
    path = tmp_path / "cal.sqlite"
    db = CalibrationDB(path)
    db.put(entry(), material="C30/37")
    with sqlite3.connect(path) as con:  # fold the WAL into the main file
        con.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    raw = bytearray(path.read_bytes())
    raw[:16] = b"garbage garbage!"
    path.write_bytes(bytes(raw))
    with pytest.raises(CalibrationDBError):
        db.put(entry(kn=5e9), material="C40/50")
    with pytest.raises(CalibrationDBError):
        db.list()
    assert path.read_bytes() == bytes(raw)  # nothing was overwritten
    raw[:16] = b"SQLite format 3\x00"
    path.write_bytes(bytes(raw))
    assert CalibrationDB(path).get("C30/37")["data"]["kn"] == 1e9


def test_missing_file(tmp_path):
    with pytest.raises(CalibrationDBError, match="does not exist"):
        CalibrationDB(tmp_path / "nope.sqlite", create=False)
    path = tmp_path / "cal.sqlite"
    db = CalibrationDB(path)
    db.put(entry(), material="x")
    for suffix in ("", "-wal", "-shm"):
        p = tmp_path / f"cal.sqlite{suffix}"
        if p.exists():
            p.unlink()
    with pytest.raises(CalibrationDBError, match="disappeared"):
        db.list()
    assert not path.exists()  # not silently re-created empty


def test_foreign_sqlite_file_is_refused(tmp_path):
    path = tmp_path / "other.sqlite"
    with sqlite3.connect(path) as con:
        con.execute("CREATE TABLE stuff (x)")
    with pytest.raises(CalibrationDBError, match="not a dshaft calibration"):
        CalibrationDB(path)


def test_default_path_uses_xdg(monkeypatch, tmp_path):
    monkeypatch.delenv("DSHAFT_CALIBRATION_DB", raising=False)
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path))
    assert default_path() == tmp_path / "dshaft" / "calibration.sqlite"
    db = CalibrationDB()
    assert db.path.exists()
