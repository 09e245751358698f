"""Commands import what they use, when they use it (issue 20): ``--help`` of every command,
``robotfmu build`` and ``import robotfmu.master`` leave python-control, scipy.signal,
matplotlib and Dask unimported. Each check runs in a fresh interpreter and reads its
``sys.modules``."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from robotfmu.cli import build_parser
from robotfmu.commands import COMMANDS

#: what a command's --help, the build and the master's import must not import
HEAVY = ("control", "scipy.signal", "matplotlib", "dask", "distributed")

_REPORT = (
    "import json, sys\n"
    f"heavy = {HEAVY!r}\n"
    "print(json.dumps(sorted(m for m in heavy if m in sys.modules)))\n"
)


def _subcommands(parser=None) -> list[str]:
    parser = parser or build_parser()
    (sub,) = (a for a in parser._actions if a.dest == "command")  # the subparsers action
    return list(sub.choices)


def _heavy_after(code: str) -> list[str]:
    """The HEAVY modules in ``sys.modules`` of a new interpreter after running ``code``."""
    proc = subprocess.run(
        [sys.executable, "-c", code + "\n" + _REPORT],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _help(argv: list[str]) -> str:
    return (
        "import contextlib, io\n"
        "from robotfmu.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    try:\n"
        f"        main({argv!r})\n"
        "    except SystemExit as exc:\n"
        "        assert exc.code == 0, exc.code\n"
    )


def test_every_subcommand_is_checked():
    assert {"build", "design", "run", "experiment", "study", "export-ssp"} <= set(_subcommands())
    assert _subcommands() == list(COMMANDS)  # each module registers the commands listed for it


def test_only_the_given_command_is_built_in_full():
    (sub,) = (a for a in build_parser("study")._actions if a.dest == "command")
    assert sub.choices["study"].get_default("func") is not None
    assert sub.choices["design"].get_default("func") is None  # a name and a help line
    assert _subcommands(build_parser(None)) == list(COMMANDS)


def test_top_level_help_imports_no_command():
    code = _help(["--help"]) + "import sys\nprint(sorted(m for m in sys.modules if m in {mods!r}))"
    mods = sorted({c.module for c in COMMANDS.values()} | {"numpy", "robotfmu.description"})
    proc = subprocess.run(
        [sys.executable, "-c", code.format(mods=mods)], capture_output=True, text=True, timeout=600
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().splitlines()[-1] == "[]"


@pytest.mark.parametrize("command", ["", *_subcommands()])
def test_help_imports_nothing_heavy(command):
    argv = [command, "--help"] if command else ["--help"]
    assert _heavy_after(_help(argv)) == [], f"robotfmu {' '.join(argv)}"


def test_import_master_imports_nothing_heavy():
    assert _heavy_after("import robotfmu.master") == []


def test_build_imports_nothing_heavy(tmp_path):
    """``robotfmu build`` in full (every kind's table, sources, XML, zip), its compiler call
    replaced by one that writes an empty library: the compiler is another process, which
    imports nothing into this one, and it would take 5 of this test's 6 s of CPU."""
    code = (
        "import contextlib, io\n"
        "from pathlib import Path\n"
        "import robotfmu.builder.platforms as p\n"
        "calls = []\n"
        "p.compile_binary = lambda src, lib, *a, **k: calls.append(Path(lib).write_bytes(b''))\n"
        "from robotfmu.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        f"    rc = main(['build', '--out', {str(tmp_path)!r}, '--quiet'])\n"
        "assert rc == 0, rc\n"
        "assert len(calls) == 5, calls\n"
    )
    assert _heavy_after(code) == []
    assert len(list(tmp_path.glob("*.fmu"))) == 5  # plant, controller x FMI 2/3, noclock


def test_the_check_sees_a_heavy_import():
    """The detector itself: the design toolkit's report does need python-control."""
    assert "control" in _heavy_after("from robotfmu.design import design_report")


def test_lazy_names_resolve_and_unknown_names_fail():
    import robotfmu.builder
    import robotfmu.design
    import robotfmu.experiments
    import robotfmu.ssp

    for pkg in (robotfmu.design, robotfmu.builder, robotfmu.experiments, robotfmu.ssp):
        for name in pkg.__all__:
            assert getattr(pkg, name) is not None, (pkg.__name__, name)
        assert set(pkg.__all__) <= set(dir(pkg))
    from robotfmu.design.discretize import discretize_pd

    assert robotfmu.design.discretize_pd is discretize_pd
    with pytest.raises(AttributeError, match="'robotfmu.design' has no attribute 'nope'"):
        robotfmu.design.nope  # noqa: B018
