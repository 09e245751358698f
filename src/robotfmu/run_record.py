"""What a result CSV was computed from -- robot, T_s, discretization method, computation delay,
horizon -- written beside it as ``RESULT.meta.json`` so that ``robotfmu animate`` and any reader
can check or pick the robot (issue 22: a UR5 trajectory was drawn as a PUMA 560 without a word).

A file beside the CSV, not comment lines inside it: fmpy's ``read_csv``, ``Result.from_csv``,
numpy and pandas read the CSV's first line as its header, so the CSV stays exactly as before.
"""

from __future__ import annotations

import json
from pathlib import Path

__all__ = ["SUFFIX", "run_record", "record_path", "write_record", "read_record"]

#: the record of ``x.csv`` is ``x.meta.json``
SUFFIX = ".meta.json"


def run_record(robot: str, ts: float, method: str, delay: int, t_end: float, **more) -> dict:
    """The record of one closed-loop run (``more``: further facts, e.g. the engine)."""
    return {"robot": robot, "ts": ts, "method": method, "delay": delay, "t_end": t_end, **more}


def record_path(csv_path: str | Path) -> Path:
    return Path(csv_path).with_suffix(SUFFIX)


def write_record(csv_path: str | Path, record: dict) -> Path:
    """Write ``record`` beside ``csv_path``; returns the record's path."""
    path = record_path(csv_path)
    path.write_text(json.dumps(record, indent=2, sort_keys=True) + "\n", encoding="utf-8")
    return path


def read_record(csv_path: str | Path) -> dict | None:
    """The record beside ``csv_path``, None if there is none; ValueError naming the file if it
    is not a JSON object."""
    path = record_path(csv_path)
    if not path.is_file():
        return None
    try:
        rec = json.loads(path.read_text(encoding="utf-8"))
    except ValueError as exc:
        raise ValueError(f"{path}: not a readable run record ({exc})") from None
    if not isinstance(rec, dict):
        raise ValueError(f"{path}: not a run record (a JSON object expected)")
    return rec
