"""Numbers printed in README.md and docs/ (results.md, studies.md, using-the-fmus.md), read back
for the tests (issue 14).

A claim is written as the document's own text with ``{}`` where a number stands, e.g.
``"grows by a factor {} per tick"``: :func:`printed` finds its one occurrence (whitespace and
line breaks collapsed, so the wrapping of the Markdown does not matter) and returns the numbers
as printed. Two ways to compare a computed value with a printed one:

- :func:`same_digits`: the computed value, rounded to as many significant digits as printed,
  is the printed number ("1.0654" takes 1.06536 but not 1.0656; "0" only 0.0; "40" takes
  39.996);
- :func:`same_order`: within a factor ``factor`` of it, for round-off numbers (the difference
  of two integrations at 1e-13 rad) whose digits depend on the platform's floating point.
"""

from __future__ import annotations

import re
from functools import cache
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = ROOT / "docs" / "using-the-fmus.md"
RESULTS_MD = ROOT / "docs" / "results.md"
STUDIES_MD = ROOT / "docs" / "studies.md"

#: a number as the documents print it (the Unicode minus too)
NUMBER = r"[-\u2212]?\d+(?:,\d{3})*(?:\.\d+)?(?:e[-\u2212+]?\d+)?"


@cache
def doc_text(path: Path) -> str:
    """The document with every run of whitespace collapsed to one space."""
    return re.sub(r"\s+", " ", Path(path).read_text(encoding="utf-8"))


def claim_regex(template: str) -> str:
    """The regex of a claim template: literal text (whitespace collapsed), ``{}`` a number."""
    parts = [re.escape(re.sub(r"\s+", " ", p)) for p in template.split("{}")]
    return f"({NUMBER})".join(parts)


def find(path: Path, template: str) -> re.Match:
    """The one match of ``template`` in ``path`` (AssertionError if none or several)."""
    matches = list(re.finditer(claim_regex(template), doc_text(path)))
    assert len(matches) == 1, (
        f"{Path(path).name}: {len(matches)} occurrences of {template!r} (expected exactly one)"
    )
    return matches[0]


def printed(path: Path, template: str) -> list[str]:
    """The numbers of the one occurrence of ``template`` in ``path``, as printed."""
    return list(find(path, template).groups())


def to_float(text: str) -> float:
    return float(text.replace("\u2212", "-").replace(",", ""))


def significant_digits(text: str) -> int:
    """Significant digits of a printed number: "0.058" 2, "1.0654" 5, "40" 2, "7e-13" 1."""
    mantissa = re.split(r"e", text.replace("\u2212", "-").lstrip("-"))[0].replace(",", "")
    digits = mantissa.replace(".", "").lstrip("0")
    return max(1, len(digits))


def same_digits(value: float, text: str) -> bool:
    """``value`` rounded to the significant digits of ``text`` is the number ``text``."""
    sig = significant_digits(text)
    return float(f"{float(value):.{sig}g}") == to_float(text)


def same_order(value: float, text: str, factor: float = 2.0) -> bool:
    """``value`` within a factor ``factor`` of the printed number (both > 0)."""
    ref = to_float(text)
    return ref > 0 and ref / factor <= float(value) <= ref * factor


def check_digits(path: Path, template: str, *values: float) -> None:
    """Each number of ``template`` in ``path`` is the matching value to its printed digits."""
    texts = printed(path, template)
    assert len(texts) == len(values), (template, texts, values)
    bad = [(t, v) for t, v in zip(texts, values, strict=True) if not same_digits(v, t)]
    assert not bad, f"{Path(path).name}: {template!r} prints {texts}, computed {list(values)}"


def check_order(path: Path, template: str, *values: float, factor: float = 2.0) -> None:
    """Each number of ``template`` in ``path`` is within ``factor`` of the matching value."""
    texts = printed(path, template)
    assert len(texts) == len(values), (template, texts, values)
    bad = [(t, v) for t, v in zip(texts, values, strict=True) if not same_order(v, t, factor)]
    assert not bad, f"{Path(path).name}: {template!r} prints {texts}, computed {list(values)}"


def table_rows(path: Path, header_start: str) -> list[list[str]]:
    """The body rows of the Markdown table whose header row starts with ``header_start``, as
    lists of stripped cells (bold marks removed)."""
    lines = Path(path).read_text(encoding="utf-8").splitlines()
    starts = [i for i, line in enumerate(lines) if line.strip().startswith(header_start)]
    assert len(starts) == 1, f"{Path(path).name}: {len(starts)} tables start {header_start!r}"
    rows = []
    for line in lines[starts[0] + 2 :]:
        s = line.strip()
        if not s.startswith("|"):
            break
        rows.append([c.strip().replace("**", "") for c in re.split(r"(?<!\\)\|", s)[1:-1]])
    return rows


def table(path: Path, header_start: str) -> dict[str, list[str]]:
    """:func:`table_rows` as first cell -> the other cells (first cells must differ)."""
    rows = table_rows(path, header_start)
    out = {r[0]: r[1:] for r in rows}
    assert len(out) == len(rows), f"{Path(path).name}: repeated first cells in {header_start!r}"
    return out
