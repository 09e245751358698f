"""FMU parameters written as TOML tables in a study spec.

TOML reads ``plant.rtol = [...]`` (unquoted) as the table ``plant = {rtol = [...]}``, and
``[factors.plant]`` likewise: both mean the FMU parameter factor ``"plant.rtol"`` (quoted, one
key). :func:`flatten_fmu_tables` turns such tables of ``[base]``, ``[factors]`` and each
``[[variants]]`` entry into the quoted keys the spec knows; a plain value under ``plant`` or
``controller`` is refused with the accepted forms.
"""

from __future__ import annotations

from typing import Any

from .factors import FMU_NAMES

__all__ = ["ACCEPTED_FORMS", "flatten_fmu_tables"]

#: the forms a spec can set an FMU parameter in (every error about it shows them)
ACCEPTED_FORMS = (
    '"plant.rtol" = [1e-8, 1e-10] (quoted key), plant.rtol = [1e-8, 1e-10] (dotted key), or a '
    "[factors.plant] table with rtol = [1e-8, 1e-10]"
)


def _flatten(table: dict[str, Any], where: str) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in table.items():
        if key not in FMU_NAMES:
            out[key] = value
            continue
        if not isinstance(value, dict) or not value:
            raise ValueError(
                f"[{where}] {key} = {value!r}: an FMU parameter is named {key}.<variable>: "
                f"write {ACCEPTED_FORMS}"
            )
        for var, v in value.items():
            name = f"{key}.{var}"
            if name in table:
                raise ValueError(
                    f"[{where}] {name} is given twice (as {name!r} and in the {key} table)"
                )
            out[name] = v
    return out


def flatten_fmu_tables(data: Any) -> Any:
    """``data`` (a spec's dict) with the FMU parameter tables of ``base``, ``factors`` and
    every variant as quoted ``fmu.variable`` keys; anything not a dict is returned as is (the
    spec's own checks name it)."""
    if not isinstance(data, dict):
        return data
    data = dict(data)
    for where in ("base", "factors"):
        if isinstance(data.get(where), dict):
            data[where] = _flatten(data[where], where)
    if isinstance(data.get("variants"), list):
        data["variants"] = [
            _flatten(v, f"variants[{i}]") if isinstance(v, dict) else v
            for i, v in enumerate(data["variants"])
        ]
    return data
