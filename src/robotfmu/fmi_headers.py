"""Where the FMI 2.0 / 3.0 C headers are: the ``c-code`` folder inside the installed fmpy.

One light module (no builder import) for both users: the FMU builder
(:func:`robotfmu.builder.compile.fmi_include_dir`) and the native engine's kernel, which hashes
the headers into its build key on the first run of every process.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["fmi_headers_dir"]


def fmi_headers_dir() -> Path:
    """The FMI 2/3 headers shipped inside the installed fmpy package
    (:class:`FileNotFoundError` if they are not there)."""
    import fmpy

    d = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (d / "fmi3Functions.h").is_file():
        raise FileNotFoundError(f"fmpy's FMI headers not found in {d} (fmpy >= 0.3.27 needed)")
    return d
