"""The study's output folder: ``runs.csv`` (one row per run), ``spec.toml`` (the spec copied),
``study.json`` (what identifies the study, for resuming).

Only the client writes, and only one: the folder is locked (``flock``) while a study writes it,
and a second client is refused with a message. Rows are appended as whole lines (one ``write``
per batch, flushed and synced), so an interrupted study (Ctrl-C, a killed client) leaves at
most a partial last line, which the next run drops; on reopening, every line that is not a
complete row of this study (cut, garbage, a run index out of range or seen before) is dropped
with a warning naming its line, so its run is done again and a run index is never there twice.
A rerun into the same folder reads the indices already there and skips them; at the end the
table is rewritten sorted by run index (atomically), so it is the same for any number of
workers and any completion order (except the wall-time column).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import warnings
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
        self._lock = _lock_folder(self.out)
        try:
            self._setup(spec)
        except BaseException:
            os.close(self._lock)
            raise

    def _setup(self, spec: StudySpec) -> None:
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
        new = True
        if self.path.exists():
            new = self._repair()
        self._fh = self.path.open("a", newline="", encoding="utf-8")
        if new:
            self._write([self.columns])

    def _repair(self) -> bool:
        """Read the rows there (into :attr:`done`, :attr:`failed`) and drop every line that is
        not a complete row of this study: a partial last line (a write cut short) silently, any
        other with a warning naming it; rewritten atomically if anything was dropped. True if
        the file has no header yet."""
        text = self.path.read_bytes().decode("utf-8", errors="replace")
        lines = text.splitlines(keepends=True)
        if lines and not lines[-1].endswith("\n"):
            lines.pop()  # a write cut short
        if not lines:
            if text:
                self.path.write_text("", encoding="utf-8")
            return True
        header = next(csv.reader([lines[0]]), None)
        if header != self.columns:
            raise StudyError(f"{self.path}: its columns are not this study's; give another --out")
        status = self.columns.index("status")
        keep, dropped = [lines[0]], []
        for no, line in enumerate(lines[1:], start=2):
            why = None
            rec = next(csv.reader([line]), [])
            if len(rec) != len(self.columns):
                why = f"{len(rec)} fields, not {len(self.columns)}"
            elif not (rec[0].isascii() and rec[0].isdigit()) or int(rec[0]) >= self.spec.n_runs:
                why = f"run {rec[0][:20]!r} is not a run index 0..{self.spec.n_runs - 1}"
            elif int(rec[0]) in self.done:
                why = f"run {rec[0]} is there already"
            if why is not None:
                dropped.append(f"line {no} ({why})")
                continue
            self.done.add(int(rec[0]))
            self.failed += rec[status] != "ok"
            keep.append(line)
        if dropped:
            shown = "; ".join(dropped[:5]) + (
                f"; and {len(dropped) - 5} more" if len(dropped) > 5 else ""
            )
            warnings.warn(
                f"{self.path}: dropped {len(dropped)} line(s) that are not a complete row of "
                f"this study, their runs are done again: {shown}",
                stacklevel=4,
            )
        if len(keep) != len(lines) or "".join(lines) != text:
            tmp = self.path.with_suffix(".csv.tmp")
            tmp.write_text("".join(keep), encoding="utf-8")
            os.replace(tmp, self.path)
        return False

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
        """Close the file and unlock the folder; ``sort``: rewrite it sorted by run index
        (atomic replace)."""
        if self._fh.closed:
            return
        try:
            self._fh.close()
            if sort:
                self._sort()
        finally:
            os.close(self._lock)

    def _sort(self) -> None:
        text = self.path.read_text(encoding="utf-8")
        lines = text.splitlines(keepends=True)
        body = sorted(lines[1:], key=lambda s: int(s.split(",", 1)[0]))
        if body == lines[1:]:
            return
        tmp = self.path.with_suffix(".csv.tmp")
        tmp.write_text(lines[0] + "".join(body), encoding="utf-8")
        os.replace(tmp, self.path)


def _lock_folder(out: Path) -> int:
    """An exclusive ``flock`` on the folder ``out`` itself (no lock file is left behind; the
    lock goes with the process), or a :class:`StudyError` if another client holds it."""
    import fcntl

    fd = os.open(out, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise StudyError(
            f"{out} is in use by another robotfmu study writing into it (its folder is "
            "locked): wait for it to finish, or give another --out"
        ) from None
    return fd
