"""The FMU builder (robotfmu.builder): valid modelDescription.xml for FMI 2.0 and 3.0, exactly the
FMI entry points exported, start values equal to the robot description bit for bit, shipped
sources that fmpy's CMake build turns into an equivalent binary, the CLI, and the wheel."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from robotfmu._fmu_src.plant.variables import plant_table
from robotfmu.builder.cgen import c_number
from robotfmu.builder.compile import BuildError, fmi_include_dir, fmu_filename, model_identifier
from robotfmu.builder.variables import Variable, check_table, families, time_variable
from robotfmu.description import load_robot

REPO = Path(__file__).resolve().parents[1]
PUMA = load_robot("puma560")


def fmi_function_names(version: int) -> set[str]:
    """Every fmi<version>*TYPE in fmpy's fmi<version>FunctionTypes.h, without TYPE."""
    text = (fmi_include_dir() / f"fmi{version}FunctionTypes.h").read_text()
    return set(re.findall(rf"\b(fmi{version}[A-Za-z0-9]+)TYPE\b", text))


def exported_symbols(fmu: str) -> set[str]:
    with zipfile.ZipFile(fmu) as z:
        so = [n for n in z.namelist() if n.startswith("binaries/") and n.endswith(".so")]
        assert len(so) == 1, so
        data = z.read(so[0])
    tmp = Path(fmu).with_suffix(".so.tmp")
    tmp.write_bytes(data)
    try:
        out = subprocess.run(
            ["nm", "-D", "--defined-only", str(tmp)], capture_output=True, text=True, check=True
        ).stdout
    finally:
        tmp.unlink()
    return {line.split()[-1] for line in out.splitlines() if line.strip()}


# ---- the variable table -------------------------------------------------------------------------
def test_plant_table_names_and_families():
    t = plant_table(PUMA)
    names = [v.name for v in t]
    assert names[0] == "time"
    n = PUMA.n
    for fam in (
        "V",
        "q",
        "qd",
        "i",
        "tau",
        "q_enc",
        "q_start",
        "qd_start",
        "px",
        "py",
        "pz",
        "roll",
        "pitch",
        "yaw",
        "ax",
        "ay",
        "az",
        "m",
        "rx",
        "ry",
        "rz",
        "Ixx",
        "Iyy",
        "Izz",
        "Ixy",
        "Iyz",
        "Ixz",
        "G",
        "Jm",
        "Bm",
        "Tc_pos",
        "Tc_neg",
        "Km",
        "Kb",
        "R",
        "V_max",
    ):
        assert [f"{fam}{j + 1}" for j in range(n)] == [names[vr] for vr in families(t)[fam]], fam
    for scalar in (
        "enc_counts",
        "rtol",
        "atol",
        "h_max",
        "gravity_x",
        "gravity_y",
        "gravity_z",
        "coulomb_friction",
    ):
        assert scalar in names
    assert not any(name.startswith("dh_") for name in names)  # one joint model: no DH in FMUs
    var = {v.name: v for v in t}
    assert var["V1"].causality == "input" and var["V1"].start == 0.0
    assert var["i3"].depends_on == ("V3",)  # i{j} = (V{j} - Kb G qd{j}) / R: diagonal
    assert var["tau3"].depends_on == tuple(f"V{j + 1}" for j in range(n))
    assert var["q3"].depends_on == ()
    assert var["R1"].min > 0 and var["m1"].min == 0.0 and var["Tc_neg2"].max == 0.0
    assert var["enc_counts"].type == "Int32" and var["coulomb_friction"].type == "Boolean"


def test_table_checks():
    with pytest.raises(ValueError, match="not a valid C identifier"):
        Variable("q-1")
    with pytest.raises(ValueError, match="below min"):
        Variable("R1", causality="parameter", variability="fixed", start=-1.0, min=0.0)
    with pytest.raises(ValueError, match="appears twice"):
        check_table([time_variable(), Variable("a", start=0.0), Variable("a", start=0.0)])
    with pytest.raises(ValueError, match="needs a start value"):
        check_table([time_variable(), Variable("u", causality="input")])
    with pytest.raises(ValueError, match="first variable"):
        check_table([Variable("u", causality="input", start=0.0)])


@pytest.mark.parametrize("name", ["puma560", "puma560_akb", "planar2", "ur5", "panda"])
def test_parameter_values_equal_the_table_starts(name):
    """robot_parameter_values (what a run sets) is the variable table's start values, bit for
    bit and type for type; a scaled description changes exactly the scaled family."""
    from robotfmu.builder.robot_params import robot_parameter_values, robot_parameters

    robot = load_robot(name)
    table = {v.name: v.start for v in robot_parameters(robot)}
    values = robot_parameter_values(robot)
    assert list(values) == list(table)
    assert all(type(values[k]) is type(table[k]) and values[k] == table[k] for k in table)
    heavier = robot_parameter_values(robot.replace(mass=robot.mass * 1.5))
    changed = {k for k in values if heavier[k] != values[k]}
    assert changed == {f"m{j + 1}" for j in range(robot.n) if robot.mass[j] != 0}


def test_c_number_round_trips():
    for x in [0.4318, -62.6111, 1e-8, 33e-6, 0.1 + 0.2, 5e-324, 1.7976931348623157e308, 0.0]:
        assert float(c_number(x)) == x
    assert c_number(3) == "3.0"


def test_switch_names_generated_for_the_c_messages():
    from robotfmu._fmu_src.controller.variables import controller_table
    from robotfmu.builder.cgen import fmu_vars_h, items_text

    assert items_text(("fl", "pid")) == "0 (fl) or 1 (pid)"
    header = fmu_vars_h(controller_table(PUMA), "x", "{t}", PUMA.n)
    assert '#define ITEMS_method "0 (tustin), 1 (prewarp), 2 (backward) or 3 (matched)"' in header
    assert '#define ITEMS_law "0 (fl) or 1 (pid)"' in header


def test_rb_max_joints_is_read_from_the_c_header(tmp_path, monkeypatch):
    from robotfmu.builder import source_tree
    from robotfmu.builder.robot_params import RB_MAX_JOINTS

    header = (REPO / "fmu_src" / "robot" / "robot_dynamics.h").read_text()
    assert f"#define RB_MAX_JOINTS {RB_MAX_JOINTS}\n" in header
    (tmp_path / "robot").mkdir()
    (tmp_path / "robot" / "x.h").write_text("#define RB_MAX_JOINTS 12\n#define OTHER 3\n")
    monkeypatch.setattr(source_tree, "fmu_src_dir", lambda: tmp_path)
    assert source_tree.header_define("robot/x.h", "RB_MAX_JOINTS") == 12
    with pytest.raises(BuildError, match="no '#define MISSING <integer>'"):
        source_tree.header_define("robot/x.h", "MISSING")


def test_every_registry_kind_is_in_the_docs_and_the_cli():
    from robotfmu.builder import cli
    from robotfmu.builder.kinds import KINDS, REGISTRY

    docs = (REPO / "docs" / "using-the-fmus.md").read_text()
    for name, kind in REGISTRY.items():
        versions = "`, `".join(f"..._fmi{v[0]}.fmu" for v in kind.fmi_versions[1:])
        row = f"| `dist/puma560_{name}_fmi{kind.fmi_versions[0][0]}.fmu`"
        assert row + (f", `{versions}`" if versions else "") + " |" in docs, name
    assert cli._WHICH["all"] == KINDS == ("plant", "controller", "controller_noclock")


def test_identifiers():
    assert model_identifier("puma560", "plant") == "puma560_plant"
    assert model_identifier("my-robot.v2", "plant") == "my_robot_v2_plant"
    assert fmu_filename("puma560", "plant", "3.0") == "puma560_plant_fmi3.fmu"


# ---- the built FMUs -----------------------------------------------------------------------------
@pytest.mark.parametrize("version", [2, 3])
def test_validate_fmu_reports_nothing(plant_fmu_paths, version):
    assert validate_fmu(plant_fmu_paths[version]) == []


@pytest.mark.parametrize("version", [2, 3])
def test_exports_exactly_the_fmi_entry_points(plant_fmu_paths, version):
    expected = fmi_function_names(version)
    assert len(expected) == (75 if version == 3 else 44)
    assert exported_symbols(plant_fmu_paths[version]) == expected


@pytest.mark.parametrize("version", [2, 3])
def test_fmu_layout(plant_fmu_paths, version):
    with zipfile.ZipFile(plant_fmu_paths[version]) as z:
        names = set(z.namelist())
    plat = "x86_64-linux" if version == 3 else "linux64"
    assert "modelDescription.xml" in names
    assert f"binaries/{plat}/puma560_plant.so" in names
    for f in ("fmu.h", "fmu_core.c", "fmu_vars.h", "fmu_vars.c", "plant_model.c"):
        assert f"sources/{f}" in names
    assert (f"sources/fmi{version}_api.c" in names) and (
        f"sources/fmi{5 - version}_api.c" not in names
    )
    md = read_model_description(plant_fmu_paths[version])
    assert md.coSimulation.modelIdentifier == "puma560_plant"
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    assert md.coSimulation.canHandleVariableCommunicationStepSize
    assert md.generationTool.startswith("robotfmu ")
    shipped = {n[len("sources/") :] for n in names if n.startswith("sources/") and n.endswith(".c")}
    listed = set(md.buildConfigurations[0].sourceFileSets[0].sourceFiles)
    assert listed == shipped
    if version == 3:
        assert "sources/buildDescription.xml" in names
    units = {u.name: u for u in md.unitDefinitions}
    assert units["V"].baseUnit.kg == 1 and units["V"].baseUnit.A == -1
    assert units["V"].baseUnit.s == -3 and units["Ohm"].baseUnit.A == -2


def test_capability_flags_match_the_behaviour(plant_fmu_paths, clocked_test_fmu_paths):
    """FMI 3.0 <CoSimulation>: a clocked FMU returns early from fmi3DoStep at a tick when
    earlyReturnAllowed (tests/test_fmi_layer.py::test_early_return_at_tick), so it must announce
    mightReturnEarlyFromDoStep; the plant never returns early and has no Event Mode."""
    plant = read_model_description(plant_fmu_paths[3]).coSimulation
    assert (plant.mightReturnEarlyFromDoStep, plant.hasEventMode) == (False, False)
    clocked = read_model_description(clocked_test_fmu_paths[3]).coSimulation
    assert (clocked.mightReturnEarlyFromDoStep, clocked.hasEventMode) == (True, True)


@pytest.mark.parametrize("version", [2, 3])
def test_log_categories_declared(plant_fmu_paths, clocked_test_fmu_paths, version):
    """<LogCategories> lists the categories the FMU logs with (fmi*SetDebugLogging accepts
    exactly these: tests/test_fmi_layer.py::test_set_debug_logging_honours_and_checks_categories),
    and the XML stays schema-valid with them."""
    from robotfmu.builder.modeldesc import LOG_CATEGORIES

    for path in (plant_fmu_paths[version], clocked_test_fmu_paths[version]):
        md = read_model_description(path)
        assert [(c.name, c.description) for c in md.logCategories] == list(LOG_CATEGORIES)
        assert validate_fmu(path) == []
    core = (REPO / "fmu_src" / "fmi" / "fmu_core.c").read_text()
    listed = re.search(r"FMU_LOG_CATEGORIES\[FMU_N_LOG_CATEGORIES\] = \{([^}]*)\}", core)
    assert re.findall(r'"(\w+)"', listed.group(1)) == [n for n, _ in LOG_CATEGORIES]


@pytest.mark.parametrize("version", [2, 3])
def test_start_values_equal_the_description_to_the_bit(plant_fmu_paths, version):
    md = read_model_description(plant_fmu_paths[version])
    var = {v.name: v for v in md.modelVariables}
    per_joint = {
        **{f"p{ax}": PUMA.joint_xyz[:, k] for k, ax in enumerate("xyz")},
        **{name: PUMA.joint_rpy[:, k] for k, name in enumerate(("roll", "pitch", "yaw"))},
        **{f"a{ax}": PUMA.joint_axis[:, k] for k, ax in enumerate("xyz")},
        "m": PUMA.mass,
        "rx": PUMA.com[:, 0],
        "ry": PUMA.com[:, 1],
        "rz": PUMA.com[:, 2],
        "Ixx": PUMA.inertia[:, 0],
        "Iyy": PUMA.inertia[:, 1],
        "Izz": PUMA.inertia[:, 2],
        "Ixy": PUMA.inertia[:, 3],
        "Iyz": PUMA.inertia[:, 4],
        "Ixz": PUMA.inertia[:, 5],
        "G": PUMA.gear_ratio,
        "Jm": PUMA.motor_inertia,
        "Bm": PUMA.viscous_friction,
        "Tc_pos": PUMA.coulomb_friction_pos,
        "Tc_neg": PUMA.coulomb_friction_neg,
        "Km": PUMA.torque_constant,
        "Kb": PUMA.back_emf_constant,
        "R": PUMA.resistance,
        "V_max": PUMA.voltage_limit,
    }
    # the C table shipped in the same FMU
    with zipfile.ZipFile(plant_fmu_paths[version]) as z:
        c_table = z.read("sources/fmu_vars.c").decode()
    c_start = {
        m.group(1): float(m.group(2))
        for m in re.finditer(r'\{"(\w+)", VT_\w+, CAUS_\w+, VAR_\w+, ([^,]+),', c_table)
    }
    for fam, values in per_joint.items():
        for j, value in enumerate(values):
            name = f"{fam}{j + 1}"
            assert float(var[name].start) == value, name  # exact equality: to the bit
            assert c_start[name] == value, name
    for k, ax in enumerate("xyz"):
        assert float(var[f"gravity_{ax}"].start) == PUMA.gravity[k]
    assert var["coulomb_friction"].start in ("false", False)
    assert var["roll2"].unit == "rad"
    # standard DH alpha_1 = 90 deg becomes joint 2's placement Rx(pi/2): roll2 = pi/2 exactly
    assert np.deg2rad(90.0) == float(var["roll2"].start)


def test_modified_dh_robot_and_other_joint_count(built_fmus):
    paths = built_fmus.kind("planar2", "plant")
    planar = load_robot("planar2")
    for v in (2, 3):
        assert validate_fmu(paths[v]) == []
        md = read_model_description(paths[v])
        names = {x.name for x in md.modelVariables}
        assert f"V{planar.n}" in names and f"V{planar.n + 1}" not in names
    akb = load_robot("puma560_akb")
    assert akb.modified_dh
    t = {v.name: v for v in plant_table(akb)}
    # modified row 2: alpha_1 = -90 deg, d_2 = 0.2435 -> placement Rx(-pi/2) Tz(d_2)
    assert t["roll2"].start == -np.pi / 2 and t["py2"].start == 0.2435


# ---- fmpy compile rebuilds the same thing -------------------------------------------------------
@pytest.mark.skipif(shutil.which("cmake") is None, reason="cmake not installed")
@pytest.mark.parametrize("version", [2])  # FMI 3: tests/test_plant_fmu.py (10 s run)
def test_fmpy_compile_rebuild_gives_same_results(plant_fmu_paths, tmp_path, version):
    from fmpy.build import build_platform_binary

    unzip = tmp_path / "fmu"
    with zipfile.ZipFile(plant_fmu_paths[version]) as z:
        z.extractall(unzip)
    shutil.rmtree(unzip / "binaries")
    (tmp_path / "build").mkdir()
    build_platform_binary(str(unzip.resolve()), build_dir=str(tmp_path / "build"))
    args = dict(
        stop_time=0.3,
        output_interval=0.01,
        start_values={"V2": 5.0, "V3": -4.0},
        output=["q2", "q3", "qd2", "i2", "tau3"],
    )
    built = simulate_fmu(plant_fmu_paths[version], **args)
    rebuilt = simulate_fmu(str(unzip), **args)
    for name in args["output"]:
        np.testing.assert_array_equal(built[name], rebuilt[name])
    assert abs(built["q2"][-1]) > 1e-3


# ---- CLI ----------------------------------------------------------------------------------------
def test_cli_build(tmp_path, capsys, monkeypatch):
    """The CLI wiring (the real build is exercised by build_fmu.py below)."""
    from robotfmu.builder import compile as comp
    from robotfmu.builder.platforms import parse_platforms
    from robotfmu.cli import main

    calls = []

    def fake_build(**kw):
        calls.append(kw)
        return [Path(kw["out_dir"]) / "planar2_plant_fmi3.fmu"]

    monkeypatch.setattr(comp, "build_fmus", fake_build)
    assert (
        main(
            [
                "build",
                "--robot",
                "planar2",
                "--fmi-version",
                "3",
                "--which",
                "plant",
                "--out",
                str(tmp_path),
            ]
        )
        == 0
    )
    assert "planar2_plant_fmi3.fmu" in capsys.readouterr().out
    assert [{k: v for k, v in c.items() if k != "progress"} for c in calls] == [
        dict(
            robot="planar2",
            fmi_versions=("3.0",),
            which=("plant",),
            out_dir=str(tmp_path),
            sanitize=False,
            platforms=parse_platforms("host"),  # the default: the host's binary only
        )
    ]
    main(["build", "--out", str(tmp_path)])
    assert calls[-1]["fmi_versions"] == ("2.0", "3.0") and calls[-1]["robot"] == "puma560"
    assert calls[-1]["which"] == ("plant", "controller", "controller_noclock")
    main(["build", "--out", str(tmp_path), "--sanitize"])
    assert calls[-1]["sanitize"] is True


def test_build_help(capsys):
    """`python build_fmu.py --help` showed "usage: build_fmu.py build [...]" (typing that
    fails) and neither help had text for --fmi-version and --which (issue 13, item 6)."""
    proc = subprocess.run(
        [sys.executable, str(REPO / "build_fmu.py"), "--help"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    from robotfmu.cli import main

    with pytest.raises(SystemExit):
        main(["build", "--help"])
    for text, usage in (
        (proc.stdout, "usage: build_fmu.py [-h]"),
        (capsys.readouterr().out, "usage: robotfmu build [-h]"),
    ):
        assert text.startswith(usage), text[:60]
        flat = " ".join(text.split())
        assert "--fmi-version {2,3,both} FMI version of the FMUs: 2, 3 or both" in flat
        assert "--which {all,controller,controller_noclock,plant} which FMUs:" in flat


def test_build_progress_on_a_terminal_only(tmp_path, monkeypatch, capsys):
    """Progress inside the build: one line per FMU on stderr when it is a terminal, nothing
    otherwise (issue 13, item 10); the FMU paths on stdout either way."""
    import io

    from robotfmu.builder import compile as comp
    from robotfmu.cli import main

    def fake_build_fmu(spec, desc, v, out_dir, fmu_src=None, sanitize=False, platforms=None):
        return Path(out_dir) / comp.fmu_filename(desc.name, spec.kind, v)

    class Tty(io.StringIO):
        def isatty(self):
            return True

    monkeypatch.setattr(comp, "build_fmu", fake_build_fmu)
    for stream, expect in ((Tty(), True), (io.StringIO(), False)):
        monkeypatch.setattr(sys, "stderr", stream)
        assert main(["build", "--robot", "planar2", "--out", str(tmp_path)]) == 0
        err = stream.getvalue()
        if expect:
            for name in ("planar2_plant_fmi2", "planar2_controller_fmi3"):
                assert name in err
            assert "build:  80% 5/5 planar2_controller_noclock_fmi3.fmu" in err
        else:
            assert err == ""
        assert capsys.readouterr().out.count(".fmu") == 5
    monkeypatch.setattr(sys, "stderr", Tty())
    assert main(["build", "--robot", "planar2", "--quiet", "--out", str(tmp_path)]) == 0
    assert sys.stderr.getvalue() == ""


def test_cli_bad_robot(tmp_path, capsys):
    from robotfmu.cli import main

    assert main(["build", "--robot", "nonexistent_arm", "--out", str(tmp_path)]) == 2
    assert "unknown robot 'nonexistent_arm'" in capsys.readouterr().err


def test_build_fmu_py_entry(tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            str(REPO / "build_fmu.py"),
            "--robot",
            "planar2",
            "--fmi-version",
            "2",
            "--which",
            "plant",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "planar2_plant_fmi2.fmu").is_file()


def test_compile_error_is_reported(tmp_path):
    from robotfmu.builder.compile import build_fmu
    from robotfmu.builder.kinds import FmuKind

    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "model_data.h").write_text("typedef struct { double x; } ModelData;\n")
    (bad / "bad_model.c").write_text('#include "fmu.h"\nint broken(void) { return }\n')
    spec = FmuKind(
        kind="bad", model_dir=bad, table=lambda r: [time_variable()], shared_dirs=("fmi",)
    )
    with pytest.raises(BuildError, match="compiling planar2_bad.so failed"):
        build_fmu(spec, load_robot("planar2"), "3.0", out_dir=tmp_path / "out")


# ---- the wheel carries the C sources ------------------------------------------------------------
def test_wheel_contains_fmu_sources_and_builds_from_them(tmp_path):
    proj = tmp_path / "proj"
    proj.mkdir()
    for f in ("pyproject.toml", "README.md"):
        shutil.copy(REPO / f, proj / f)
    ignore = shutil.ignore_patterns("__pycache__", "*.egg-info", "*.so", "*.o")
    shutil.copytree(REPO / "src", proj / "src", ignore=ignore)
    shutil.copytree(REPO / "fmu_src", proj / "fmu_src", ignore=ignore)
    wheels = tmp_path / "wheels"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(wheels), str(proj)],
        check=True,
        timeout=300,
        capture_output=True,
    )
    (whl,) = wheels.glob("robotfmu-*.whl")
    with zipfile.ZipFile(whl) as z:
        names = z.namelist()
        assert "robotfmu/_fmu_src/fmi/fmu.h" in names
        assert "robotfmu/_fmu_src/plant/plant_model.c" in names
        assert "robotfmu/_fmu_src/plant/variables.py" in names  # the table beside its C
        assert "robotfmu/_fmu_src/controller/variables.py" in names
        assert "robotfmu/master/native_kernel.c" in names  # compiled on first use
        site = tmp_path / "site"
        z.extractall(site)
    # the installed package builds from its own copy of the sources, from anywhere
    code = (
        "from robotfmu.builder.compile import fmu_src_dir, build_fmus;"
        "print(fmu_src_dir());"
        f"print(build_fmus('planar2', ['3.0'], ['plant'], out_dir={str(tmp_path / 'd')!r}))"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(site)},
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert str(site / "robotfmu" / "_fmu_src") in proc.stdout
    assert (tmp_path / "d" / "planar2_plant_fmi3.fmu").is_file()
