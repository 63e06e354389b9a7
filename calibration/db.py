"""``CalibrationDB``: calibrated micro-parameters in a SQLite file (the seed's
"database for future modeling", 5.5.3.2).

Each entry is keyed by material, packing, orientation, spacing (m; the particle
diameter for collision fits), contact law, rotations, dshaft version and kind
(bulk/bar/collision); ``put`` replaces the entry with the same key inside one
transaction. The default file is ``$DSHAFT_CALIBRATION_DB``, else
``$XDG_DATA_HOME/dshaft/calibration.sqlite``, else
``~/.local/share/dshaft/calibration.sqlite``.

Safety: SQLite transactions are atomic, so a crash or a failed write never loses
earlier entries; the file runs in WAL mode with a busy timeout and ``BEGIN
IMMEDIATE`` writes, so several processes may write at once. A file that is not a
readable calibration database raises ``CalibrationDBError`` (an ``InputError``)
naming the file, and it is never overwritten or re-initialised; a file that was
there when opened and has since vanished raises too, instead of silently starting
an empty one.
"""

from __future__ import annotations

import json
import os
import sqlite3
import time
from pathlib import Path

import numpy as np

from dshaft._version import __version__
from dshaft.errors import InputError

SCHEMA_VERSION = 1
KEY_FIELDS = ("material", "packing", "orientation", "spacing", "contact", "rotations",
              "version", "kind")


class CalibrationDBError(InputError):
    """The calibration database file is missing, corrupt or not one of ours."""


def default_path() -> Path:
    env = os.environ.get("DSHAFT_CALIBRATION_DB")
    if env:
        return Path(env)
    base = os.environ.get("XDG_DATA_HOME") or os.path.join(
        os.path.expanduser("~"), ".local", "share")
    return Path(base) / "dshaft" / "calibration.sqlite"


def _version() -> str:
    return str(__version__)


def _json_default(obj):
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    return float(obj)


class CalibrationDB:
    """A calibration database at ``path`` (default: ``default_path()``).

    ``create``: make the file (and its folder) when it does not exist; with
    ``create=False`` a missing file is an error.
    """

    def __init__(self, path=None, create: bool = True, timeout_s: float = 60.0):
        self.path = Path(path) if path is not None else default_path()
        self.timeout_s = float(timeout_s)
        existed = self.path.exists()
        if not existed and not create:
            raise CalibrationDBError(f"calibration database {self.path} does not exist")
        if self.path.exists() and self.path.is_dir():
            raise CalibrationDBError(f"calibration database {self.path} is a directory")
        if not existed:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        with self._connect(must_exist=existed) as con:
            self._init_schema(con)

    # -- connection ---------------------------------------------------------------
    def _connect(self, must_exist: bool = True):
        if must_exist and not self.path.exists():
            raise CalibrationDBError(
                f"calibration database {self.path} has disappeared since it was opened; "
                "restore it from a backup or open a new one explicitly")
        mode = "rw" if must_exist else "rwc"
        try:
            con = sqlite3.connect(f"file:{self.path}?mode={mode}", uri=True,
                                  timeout=self.timeout_s, isolation_level=None)
            con.execute(f"PRAGMA busy_timeout = {int(self.timeout_s * 1000)}")
            return _Connection(con, self.path)
        except sqlite3.Error as exc:
            raise CalibrationDBError(
                f"cannot open calibration database {self.path}: {exc}") from None

    def _init_schema(self, con) -> None:
        try:
            tables = {r[0] for r in con.execute(
                "SELECT name FROM sqlite_master WHERE type='table'")}
            if "calibrations" in tables:
                self._check_meta(con)
                return
            if tables:
                raise CalibrationDBError(
                    f"{self.path} is an SQLite file but not a dshaft calibration database "
                    f"(tables: {', '.join(sorted(tables))}); it was left untouched")
            con.execute("PRAGMA journal_mode=WAL")
            con.execute("BEGIN IMMEDIATE")
            con.execute("CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT)")
            con.execute(
                "CREATE TABLE IF NOT EXISTS calibrations ("
                " id INTEGER PRIMARY KEY AUTOINCREMENT, material TEXT NOT NULL,"
                " packing TEXT NOT NULL, orientation TEXT NOT NULL, spacing REAL NOT NULL,"
                " contact TEXT NOT NULL, rotations INTEGER NOT NULL, version TEXT NOT NULL,"
                " kind TEXT NOT NULL, created REAL NOT NULL, notes TEXT, data TEXT NOT NULL,"
                " UNIQUE (material, packing, orientation, spacing, contact, rotations,"
                " version, kind))")
            con.execute("INSERT OR IGNORE INTO meta VALUES ('schema', ?)",
                        (str(SCHEMA_VERSION),))
            con.execute("COMMIT")
        except sqlite3.DatabaseError as exc:
            raise CalibrationDBError(
                f"{self.path} is not a readable calibration database ({exc}); it was left "
                "untouched: move it aside to start a new one") from None

    def _check_meta(self, con) -> None:
        row = con.execute("SELECT value FROM meta WHERE key='schema'").fetchone()
        if row is None or int(row[0]) > SCHEMA_VERSION:
            raise CalibrationDBError(
                f"{self.path}: unknown calibration schema {row and row[0]!r}")

    # -- public API ----------------------------------------------------------------
    def put(self, fit, material: str, notes: str = "") -> dict:
        """Store a ``WaveSpeedFit`` or ``RestitutionFit`` (or a dict with the key
        fields) under ``material``; returns the stored key."""
        if not isinstance(material, str) or not material.strip():
            raise InputError("material must be a non-empty string, e.g. 'C30/37'")
        data = fit.to_dict() if hasattr(fit, "to_dict") else dict(fit)
        key = {
            "material": material,
            "packing": str(data.get("packing", "fcc")),
            "orientation": str(data.get("orientation", "")),
            "spacing": float(data["spacing"]),
            "contact": str(data.get("contact", "bonded-linear")),
            "rotations": int(bool(data.get("rotations", False))),
            "version": str(data.get("version", _version())),
            "kind": str(data.get("kind", "bulk")),
        }
        payload = json.dumps(data, default=_json_default, allow_nan=True)
        with self._connect() as con:
            con.execute("BEGIN IMMEDIATE")
            con.execute(
                "DELETE FROM calibrations WHERE material=? AND packing=? AND "
                "orientation=? AND abs(spacing - ?) <= 1e-9 * abs(?) AND contact=? AND "
                "rotations=? AND version=? AND kind=?",
                (key["material"], key["packing"], key["orientation"], key["spacing"],
                 key["spacing"], key["contact"], key["rotations"], key["version"],
                 key["kind"]))
            con.execute(
                "INSERT INTO calibrations (material, packing, orientation, spacing, "
                "contact, rotations, version, kind, created, notes, data) "
                "VALUES (?,?,?,?,?,?,?,?,?,?,?)",
                tuple(key[k] for k in KEY_FIELDS) + (time.time(), notes, payload))
            con.execute("COMMIT")
        key["rotations"] = bool(key["rotations"])
        return key

    def get(self, material: str, **key) -> dict:
        """The newest entry matching ``material`` and the given key fields
        (spacing matched to 1e-9 relative; ``version`` defaults to any)."""
        rows = self._select(material, key)
        if not rows:
            stored = self._select(material, {})
            have = "; stored for this material: " + ", ".join(
                _describe(r) for r in stored) if stored else " (none stored)"
            raise CalibrationDBError(
                f"no calibration for material={material!r} "
                f"{', '.join(f'{k}={v!r}' for k, v in key.items())} in {self.path}{have}")
        return rows[0]

    def list(self) -> list[dict]:
        """All entries, newest first (key fields, created, notes, data)."""
        return self._select(None, {})

    def _select(self, material, key) -> list[dict]:
        unknown = set(key) - set(KEY_FIELDS)
        if unknown:
            raise InputError(f"unknown key field {min(unknown)!r}; use "
                             f"{', '.join(KEY_FIELDS[1:])}")
        where, args = [], []
        if material is not None:
            where.append("material=?")
            args.append(material)
        for name, value in key.items():
            if value is None:
                continue
            if name == "spacing":
                where.append("abs(spacing - ?) <= 1e-9 * abs(?)")
                args += [float(value), float(value)]
            else:
                where.append(f"{name}=?")
                args.append(int(bool(value)) if name == "rotations" else str(value))
        sql = ("SELECT material, packing, orientation, spacing, contact, rotations, "
               "version, kind, created, notes, data FROM calibrations")
        if where:
            sql += " WHERE " + " AND ".join(where)
        sql += " ORDER BY created DESC, id DESC"
        with self._connect() as con:
            rows = con.execute(sql, args).fetchall()
        out = []
        for r in rows:
            entry = dict(zip(KEY_FIELDS + ("created", "notes"), r[:10]))
            entry["rotations"] = bool(entry["rotations"])
            entry["data"] = json.loads(r[10])
            out.append(entry)
        return out


def _describe(entry) -> str:
    return (f"{entry['kind']} {entry['packing']} [{entry['orientation']}] "
            f"d={entry['spacing']:g} {entry['contact']} rot={entry['rotations']} "
            f"v{entry['version']}")


class _Connection:
    """A sqlite3 connection as a context manager that closes itself and turns
    low-level errors into ``CalibrationDBError``."""

    def __init__(self, con, path):
        self.con, self.path = con, path

    def execute(self, sql, args=()):
        try:
            return self.con.execute(sql, args)
        except sqlite3.DatabaseError as exc:
            if self.con.in_transaction:
                self.con.execute("ROLLBACK")
            if isinstance(exc, sqlite3.OperationalError) and "locked" in str(exc):
                raise CalibrationDBError(
                    f"calibration database {self.path} stayed locked: {exc}") from None
            raise CalibrationDBError(
                f"{self.path} is not a readable calibration database ({exc}); it was "
                "left untouched: move it aside to start a new one") from None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.con.close()
        return False

