"""The study's output folder: ``runs.csv`` (one row per run), ``spec.toml`` (the spec copied),
``study.json`` (what identifies the study, for resuming).

Only the client writes. Rows are appended as whole lines (one ``write`` per batch, flushed and
synced), so an interrupted study (Ctrl-C, a killed client) leaves at most a partial last line,
which the next run drops; a run index is never written twice. A rerun into the same folder
reads the indices already there and skips them; at the end the table is rewritten sorted by
run index (atomically), so it is the same for any number of workers and any completion order
(except the wall-time column).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from .metrics import metric_columns
from .spec import StudyError, StudySpec

__all__ = ["StudyTable", "columns", "read_rows", "RUNS_CSV", "SPEC_TOML", "STUDY_JSON"]

RUNS_CSV, SPEC_TOML, STUDY_JSON = "runs.csv", "spec.toml", "study.json"
_TEXT = {"variant", "status", "verdict", "engine", "error"}


def columns(spec: StudySpec) -> list[str]:
    """The table's columns: run, variant, the varied factors, sample, seed, status, the metrics,
    the master's engine that ran it (native or python), wall time, error message."""
    return [
        "run",
        "variant",
        *spec.varied,
        "sample",
        "seed",
        "status",
        *metric_columns(spec.robot.n),
        "engine",
        "wall_time_s",
        "error",
    ]


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def _parse(v: str, name: str) -> Any:
    if name in _TEXT:
        return v
    if v in ("true", "false"):
        return v == "true"
    if v == "":
        return math.nan
    try:
        return int(v)
    except ValueError:
        pass
    try:
        return float(v)
    except ValueError:
        return v


def read_rows(path: str | Path) -> list[dict[str, Any]]:
    """The rows of a ``runs.csv`` with numbers as numbers (complete lines only)."""
    text = Path(path).read_text(encoding="utf-8")
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    reader = csv.DictReader(io.StringIO(text))
    return [{k: _parse(v, k) for k, v in r.items()} for r in reader]


class StudyTable:
    """``runs.csv`` of ``spec`` in ``out``: created, or reopened to resume (after checking that
    the folder holds the same study)."""

    def __init__(self, out: str | Path, spec: StudySpec) -> None:
        self.out = Path(out)
        self.spec = spec
        self.columns = columns(spec)
        self.path = self.out / RUNS_CSV
        self.done: set[int] = set()
        self.failed = 0
        self.out.mkdir(parents=True, exist_ok=True)
        ident = {"name": spec.name, "n_runs": spec.n_runs, "columns": self.columns,
                 "spec": json.loads(spec.canonical())}  # fmt: skip
        ident_path = self.out / STUDY_JSON
        if ident_path.exists():
            old = json.loads(ident_path.read_text(encoding="utf-8"))
            if old != ident:
                diff = sorted(k for k in set(old.get("spec", {})) | set(ident["spec"])
                              if old.get("spec", {}).get(k) != ident["spec"].get(k))  # fmt: skip
                raise StudyError(
                    f"{self.out} holds the runs of another study ({old.get('name')!r}, "
                    f"{old.get('n_runs')} runs; differs in {diff or 'its columns'}): give "
                    "another --out, or delete the folder to start over"
                )
        elif self.path.exists():
            raise StudyError(
                f"{self.path} exists but {ident_path} does not: not a study folder of this "
                "version; give another --out"
            )
        else:
            ident_path.write_text(json.dumps(ident, indent=1) + "\n", encoding="utf-8")
        spec_path = self.out / SPEC_TOML
        if not spec_path.exists():
            spec_path.write_text(spec.source_text or spec.to_toml(), encoding="utf-8")
        self._open()

    def _open(self) -> None:
        if self.path.exists():
            self._repair()
            with self.path.open(newline="", encoding="utf-8") as fh:
                reader = csv.reader(fh)
                header = next(reader, None)
                if header is not None and header != self.columns:
                    raise StudyError(
                        f"{self.path}: its columns are not this study's; give another --out"
                    )
                status = self.columns.index("status")
                for rec in reader:
                    if len(rec) != len(self.columns):
                        continue  # cannot happen with whole-line writes; never counted as done
                    self.done.add(int(rec[0]))
                    self.failed += rec[status] != "ok"
            new = header is None
        else:
            new = True
        self._fh = self.path.open("a", newline="", encoding="utf-8")
        if new:
            self._write([self.columns])

    def _repair(self) -> None:
        """Drop a partial last line (a write cut short)."""
        data = self.path.read_bytes()
        if data and not data.endswith(b"\n"):
            keep = data.rfind(b"\n") + 1
            with self.path.open("r+b") as fh:
                fh.truncate(keep)

    def _write(self, records: Iterable[list[str]]) -> None:
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerows(records)
        self._fh.write(buf.getvalue())
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def append(self, rows: Iterable[Mapping[str, Any]]) -> int:
        """Append the rows whose run is not in the table yet; returns how many were new."""
        records = []
        for r in rows:
            idx = int(r["run"])
            if idx in self.done:
                continue
            self.done.add(idx)
            self.failed += r.get("status") != "ok"
            records.append([_cell(r.get(c)) for c in self.columns])
        if records:
            self._write(records)
        return len(records)

    def close(self, sort: bool = True) -> None:
        """Close the file; ``sort``: rewrite it sorted by run index (atomic replace)."""
        if self._fh.closed:
            return
        self._fh.close()
        if not sort:
            return
        text = self.path.read_text(encoding="utf-8")
        lines = text.splitlines(keepends=True)
        body = sorted(lines[1:], key=lambda s: int(s.split(",", 1)[0]))
        if body == lines[1:]:
            return
        tmp = self.path.with_suffix(".csv.tmp")
        tmp.write_text(lines[0] + "".join(body), encoding="utf-8")
        os.replace(tmp, self.path)
