"""Bad input from a user, on the CLI and the Python APIs: a Python exception whose message names
the argument and the value (the CLI: an ``error:`` line and exit code 2), never a traceback and
never a silently wrong result. Each test here failed before the fix it goes with.

Fast: no FMU is built beyond the session fixtures of conftest.py, and every bad value is
rejected before anything is simulated.
"""

from __future__ import annotations

import math
import zipfile
from pathlib import Path

import numpy as np
import pytest

from robotfmu.cli import main
from robotfmu.master import ConfigurationError, CoSimulation, cosimulate


def _cli_error(capsys, argv: list[str]) -> str:
    """Run ``robotfmu argv``; assert exit code 2 and one ``error:`` line; return stderr."""
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == 2, err
    assert f"robotfmu {argv[0]}: error: " in err
    assert "Traceback" not in err
    return err


@pytest.fixture()
def a_file(tmp_path) -> Path:
    f = tmp_path / "afile"
    f.write_text("not a directory")
    return f


@pytest.fixture()
def corrupt_fmu(tmp_path) -> Path:
    f = tmp_path / "corrupt.fmu"
    f.write_bytes(b"this is not a zip archive")
    return f


@pytest.fixture()
def empty_fmu(tmp_path) -> Path:
    f = tmp_path / "empty.fmu"
    with zipfile.ZipFile(f, "w") as z:
        z.writestr("readme.txt", "no modelDescription.xml here")
    return f


# --------------------------------------------------------------------------------------------
# CLI
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "argv",
    [
        ["build", "--which", "plant", "--fmi-version", "2"],
        ["experiment", "analog", "--stop-time", "0.02"],
        ["run", "--no-sweeps"],
    ],
)
def test_cli_output_dir_is_a_file(capsys, a_file, argv):
    """--out naming a file: an error line saying so (was a FileExistsError traceback)."""
    err = _cli_error(capsys, [*argv, "--out", str(a_file)])
    assert str(a_file) in err
    assert "a file is where a directory is needed" in err or "is a file, not a directory" in err


def test_cli_output_dir_below_a_file(capsys, a_file):
    err = _cli_error(
        capsys, ["experiment", "analog", "--stop-time", "0.02", "--out", f"{a_file}/x"]
    )
    assert f"{a_file}/x: Not a directory" in err


def test_cli_robot_is_a_directory(capsys, tmp_path):
    """--robot naming a directory (was an IsADirectoryError traceback)."""
    err = _cli_error(capsys, ["build", "--robot", str(tmp_path), "--out", str(tmp_path)])
    assert f"{tmp_path}: Is a directory" in err


@pytest.mark.parametrize("engine", ["fmu", "sampled"])
def test_cli_zero_horizon_is_an_error(capsys, tmp_path, engine):
    """--stop-time 0 gave a results table of zeros and exit code 0."""
    err = _cli_error(
        capsys,
        ["experiment", "digital", "--stop-time", "0", "--engine", engine, "--out", str(tmp_path)],
    )
    assert "--stop-time 0.0: must be a finite number > 0 [s]" in err


@pytest.mark.parametrize("name", ["backemf", "ts-sweep"])
def test_cli_zero_horizon_sweeps(capsys, tmp_path, name):
    err = _cli_error(capsys, ["experiment", name, "--stop-time", "0", "--out", str(tmp_path)])
    assert "--stop-time 0.0: must be a finite number > 0 [s]" in err


@pytest.mark.parametrize("ts", ["0", "nan"])
def test_cli_pid_speed_bad_ts(capsys, tmp_path, ts):
    """--step-size 0 was a ZeroDivisionError traceback, nan "cannot convert float NaN"."""
    err = _cli_error(capsys, ["experiment", "pid-speed", "--step-size", ts, "--out", str(tmp_path)])
    assert f"--step-size {float(ts)}: must be a finite number > 0 [s]" in err


def test_cli_fmu_engine_names_ts(capsys, tmp_path):
    """--step-size 0 on the FMU engine named only the master's 'step size'."""
    err = _cli_error(capsys, ["experiment", "digital", "--step-size", "0", "--out", str(tmp_path)])
    assert "--step-size 0.0: must be a finite number > 0 [s]" in err


def test_cli_run_non_multiple_ts_before_any_work(capsys, tmp_path):
    """A T_s that does not divide the horizon: reported up front, naming t_end and T_s (was
    the master's message after the design figures and the analog run)."""
    err = _cli_error(capsys, ["run", "--step-size", "0.0123", "--out", str(tmp_path)])
    assert "--stop-time 3.0 is not an integer multiple of --step-size 0.0123" in err
    assert not any(tmp_path.iterdir())  # nothing was computed or written


@pytest.mark.parametrize("value", ["nan", "-1"])
def test_cli_run_bad_check_horizon(capsys, tmp_path, value):
    """--check-horizon nan silently checked the whole horizon; -1 failed late as 't_end'."""
    err = _cli_error(capsys, ["run", "--check-horizon", value, "--out", str(tmp_path)])
    assert f"--check-horizon {float(value)}: must be a finite number >= 0 [s]" in err


# -- export-ssp (FMI 2 FMUs of the session fixture)
@pytest.fixture()
def fmu2(plant_fmu_paths, controller_fmu_paths) -> list[str]:
    return ["--plant", plant_fmu_paths[2], "--controller", controller_fmu_paths[2]]


@pytest.mark.parametrize("which", ["corrupt_fmu", "empty_fmu"])
def test_cli_export_ssp_unreadable_fmu(capsys, request, tmp_path, controller_fmu_paths, which):
    """A corrupt zip / a zip without modelDescription.xml: was a BadZipFile/KeyError traceback."""
    bad = request.getfixturevalue(which)
    argv = ["export-ssp", "--plant", str(bad), "--controller", controller_fmu_paths[2]]
    err = _cli_error(capsys, [*argv, "--output-file", str(tmp_path / "x.ssp")])
    assert f"{bad}: not a readable FMU" in err


def test_cli_export_ssp_out_is_a_directory(capsys, tmp_path, fmu2):
    """--out naming a directory: was an IsADirectoryError traceback (and a stray .part)."""
    err = _cli_error(capsys, ["export-ssp", *fmu2, "--output-file", str(tmp_path)])
    assert f"the output {tmp_path} is a directory" in err
    assert not Path(f"{tmp_path}.part").exists()


@pytest.mark.parametrize(
    "setting, message",
    [
        ("controller.Kp=abc", "controller.Kp = 'abc': expected a number"),
        ("controller.method=1.5", "controller.method = '1.5': expected an integer or one of"),
        ("controller.Ts=abc", "controller.Ts = 'abc': expected a number"),
    ],
)
def test_cli_export_ssp_bad_set_value_names_the_variable(capsys, tmp_path, fmu2, setting, message):
    """Was 'could not convert string to float: 'abc'' without the variable."""
    argv = ["export-ssp", *fmu2, "--set", setting, "--output-file", str(tmp_path / "x.ssp")]
    assert message in _cli_error(capsys, argv)


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--step-size", "0.003"], "step_size = 0.003 s does not divide the controller's"),
        (["--step-size", "0.02"], "step_size = 0.02 s does not divide the controller's"),
        (["--stop-time", "0.055"], "stop_time = 0.055 s is not an integer multiple of step_size"),
    ],
)
def test_cli_export_ssp_inconsistent_steps(capsys, tmp_path, fmu2, extra, message):
    """Was exported without complaint (the controller then samples stale measurements)."""
    argv = ["export-ssp", *fmu2, *extra, "--output-file", str(tmp_path / "x.ssp")]
    assert message in _cli_error(capsys, argv)


def test_cli_export_ssp_dividing_step_still_works(capsys, tmp_path, fmu2):
    out = tmp_path / "x.ssp"
    assert main(["export-ssp", *fmu2, "--step-size", "0.005", "--output-file", str(out)]) == 0
    assert out.is_file()


# --------------------------------------------------------------------------------------------
# robotfmu.ssp.export_ssp with the wrong FMUs
# --------------------------------------------------------------------------------------------
def test_export_ssp_swapped_fmus(tmp_path, plant_fmu_paths, controller_fmu_paths):
    """Plant and controller swapped: was "no parameter 'delay'" (or a causality error deep in
    write_ssp); now says which FMU has which causality."""
    from robotfmu.ssp import export_ssp

    p, c = plant_fmu_paths[2], controller_fmu_paths[2]
    with pytest.raises(
        ValueError, match=r"as the plant: V1 has causality 'output', not 'input' .*swapped"
    ):
        export_ssp(tmp_path / "x.ssp", c, p)
    with pytest.raises(
        ValueError, match=r"as the controller: q1 has causality 'output', not 'input'"
    ):
        export_ssp(tmp_path / "x.ssp", p, p, delay=None)
    with pytest.raises(TypeError, match=r"FMU path = None: must be a str or os.PathLike"):
        export_ssp(tmp_path / "x.ssp", p, None)
    assert not (tmp_path / "x.ssp").exists()


# --------------------------------------------------------------------------------------------
# robotfmu.master
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"step_size": math.inf}, "step_size = inf: must be a finite number"),
        ({"step_size": "0.01"}, "step_size = '0.01': must be a number"),
        ({"step_size": None}, "step_size = None: must be a number"),
        ({"stop_time": math.inf}, "stop_time = inf: must be a finite number"),
        ({"start_time": math.inf, "stop_time": math.inf}, "start_time = inf"),
        ({"relative_tolerance": -1.0}, "relative_tolerance = -1.0: must be > 0"),
        ({"relative_tolerance": math.nan}, "relative_tolerance = nan: must be a finite"),
    ],
)
def test_cosimulation_bad_times(kwargs, message):
    """stop_time inf was an OverflowError, start = stop = inf a 1-tick run, inf step a
    misleading 'not an integer multiple', a bad tolerance was passed on silently."""
    args = {"step_size": 0.01, "stop_time": 0.05} | kwargs
    with pytest.raises(ConfigurationError, match=message.replace("(", r"\(")):
        CoSimulation(**args)


@pytest.mark.parametrize(
    "name, value, message",
    [
        ("enc_counts", 1.7, r"enc_counts \((Integer|Int32)\) = 1.7: expected an integer"),
        ("enc_counts", 2**40, r"enc_counts \((Integer|Int32)\) = 1099511627776: out of the"),
        ("enc_counts", "12", r"enc_counts \((Integer|Int32)\) = '12': expected an integer"),
        ("coulomb_friction", 0.5, r"coulomb_friction \(Boolean\) = 0.5: expected True or False"),
        ("coulomb_friction", 2, r"coulomb_friction \(Boolean\) = 2: expected True or False"),
        ("q_start1", "abc", r"q_start1 \((Real|Float64)\) = 'abc': expected a number"),
        ("q_start1", "0.5", r"q_start1 \((Real|Float64)\) = '0.5': expected a number"),
        ("q_start1", None, r"q_start1 \((Real|Float64)\) = None: expected a number"),
    ],
)
@pytest.mark.parametrize("version", [2, 3])
def test_start_value_of_the_wrong_type(plant_fmu_paths, version, name, value, message):
    """fmpy converts silently: 1.7 -> Integer 1, 0.5 -> Boolean true, 2**40 -> Int32 0; 'abc'
    failed at run time without naming the variable. Now add_fmu rejects them."""
    sim = CoSimulation(step_size=0.01, stop_time=0.05)
    with pytest.raises(ConfigurationError, match=r"FMU 'plant': start value " + message):
        sim.add_fmu("plant", plant_fmu_paths[version], start_values={name: value})


@pytest.mark.parametrize(
    "values",
    [
        {"enc_counts": 4.0, "coulomb_friction": 1, "q_start1": 1},
        {
            "enc_counts": np.int64(4),
            "coulomb_friction": np.bool_(True),
            "q_start1": np.float32(0.5),
        },
        {"coulomb_friction": "false", "q_start1": (0.5, "rad")},
    ],
)
def test_start_values_of_the_right_type_are_accepted(plant_fmu_paths, values):
    sim = CoSimulation(step_size=0.01, stop_time=0.05)
    sim.add_fmu("plant", plant_fmu_paths[3], start_values=values)


@pytest.mark.parametrize("interval", ["x", math.nan, None])
def test_clock_interval_not_a_number(controller_fmu_paths, interval):
    """'x' was "could not convert string to float" (a plain ValueError, no clock named)."""
    sim = CoSimulation(step_size=0.01, stop_time=0.05)
    with pytest.raises(ConfigurationError, match=r"FMU 'c': clock_intervals\['sample'\] = "):
        sim.add_fmu("c", controller_fmu_paths[3], clock_intervals={"sample": interval})


def test_master_argument_types(plant_fmu_paths):
    """Were TypeError/AttributeError messages that named neither argument nor value."""
    sim = CoSimulation(step_size=0.01, stop_time=0.05)
    with pytest.raises(ConfigurationError, match=r"FMU 'p': path = None must be the path"):
        sim.add_fmu("p", None)
    with pytest.raises(ConfigurationError, match=r"start_values = \[1\] must be a mapping"):
        sim.add_fmu("p", plant_fmu_paths[3], start_values=[1])
    with pytest.raises(ConfigurationError, match=r"fmus = \[.*\] must be a mapping instance"):
        cosimulate([plant_fmu_paths[3]], [], step_size=0.01, stop_time=0.05)
    with pytest.raises(ConfigurationError, match=r"connections = 'plant.q1' must be \(source"):
        cosimulate({"plant": plant_fmu_paths[3]}, "plant.q1", step_size=0.01, stop_time=0.05)
    sim.add_fmu("plant", plant_fmu_paths[3])
    with pytest.raises(ConfigurationError, match=r"record_every = 1.5: must be an integer"):
        sim.run(record_every=1.5)
    with pytest.raises(ConfigurationError, match=r"record = 'plant.q1' must be a list"):
        sim.run(record="plant.q1")


# --------------------------------------------------------------------------------------------
# robotfmu.sampled, robotfmu.experiments
# --------------------------------------------------------------------------------------------
def test_sampled_bad_arguments():
    from robotfmu.control import ControllerConfig
    from robotfmu.description import load_robot
    from robotfmu.sampled import simulate_analog, simulate_sampled

    robot, cfg = load_robot("planar2"), ControllerConfig()
    for ts in ("0.01", None, True):  # "must be real number, not str"; True ran at T_s = 1 s
        with pytest.raises(TypeError, match=rf"sampling period ts = {ts!r}: must be a number"):
            simulate_sampled(robot, cfg, ts, 0.02)
    with pytest.raises(TypeError, match=r"t_end = '1': must be a number"):
        simulate_sampled(robot, cfg, 0.01, "1")
    with pytest.raises(ValueError, match=r"q0 has 3 values: the robot has 2 joints"):
        simulate_sampled(robot, cfg, 0.01, 0.02, q0=np.zeros(3))
    with pytest.raises(TypeError, match=r"controller = 'tustin': must be a ControllerConfig"):
        simulate_sampled(robot, "tustin", 0.01, 0.02)
    for step in (0.0, math.nan):  # ZeroDivisionError, 'cannot convert float NaN to integer'
        with pytest.raises(ValueError, match=rf"output_step = {step} s: must be a finite"):
            simulate_analog(robot, 0.1, output_step=step)


def test_experiments_check_times_before_work(tmp_path):
    from robotfmu.description import load_robot
    from robotfmu.experiments.paper import paper_scenario
    from robotfmu.experiments.runner import run_all
    from robotfmu.validators import check_times

    check_times(0.01, 3.0)
    check_times(0.001, 0.5)
    with pytest.raises(ValueError, match=r"t_end = 0.001 s is not an integer multiple of T_s"):
        check_times(0.01, 0.001)
    robot = load_robot("planar2")
    with pytest.raises(ValueError, match=r"cross_check_horizon = nan s"):
        paper_scenario(tmp_path, robot, cross_check_horizon=math.nan)
    with pytest.raises(ValueError, match=r"engine = 'fmus': choose one of"):
        run_all(tmp_path, robot, engine="fmus")
    assert not any(tmp_path.iterdir())


# --------------------------------------------------------------------------------------------
# robotfmu.builder.build_fmus
# --------------------------------------------------------------------------------------------
def test_build_fmus_arguments(tmp_path, a_file, monkeypatch):
    """which="plant" built kind 'p' ("unknown FMU kind 'p'"), fmi_versions="3.0" version '.';
    a typo in the second kind failed after the first was built; out_dir a file was a bare
    FileExistsError."""
    from robotfmu.builder import compile as comp

    built = []
    monkeypatch.setattr(comp, "build_fmu", lambda spec, desc, v, **kw: built.append((spec, v)))
    comp.build_fmus("planar2", fmi_versions="3.0", which="plant", out_dir=tmp_path)
    assert [(s.kind, v) for s, v in built] == [("plant", "3.0")]
    built.clear()
    with pytest.raises(ValueError, match=r"unknown FMU kind 'contrller'"):
        comp.build_fmus("planar2", which=["plant", "contrller"], out_dir=tmp_path)
    assert built == []
    with pytest.raises(ValueError, match=r"FMI version '4.0': expected '2.0' or '3.0'"):
        comp.build_fmus("planar2", fmi_versions=["4.0"], out_dir=tmp_path)
    with pytest.raises(NotADirectoryError, match=rf"Not a directory: '{a_file}'"):
        comp.build_fmus("planar2", which="plant", out_dir=a_file)


# --------------------------------------------------------------------------------------------
# checked and already right (kept so they stay right)
# --------------------------------------------------------------------------------------------
def test_master_setup_errors_already_right(
    tmp_path, plant_fmu_paths, controller_fmu_paths, corrupt_fmu, empty_fmu
):
    p, c = plant_fmu_paths[3], controller_fmu_paths[3]
    me = tmp_path / "me.fmu"  # a model-exchange-only FMU
    with zipfile.ZipFile(plant_fmu_paths[2]) as z:
        xml = z.read("modelDescription.xml").decode()
    with zipfile.ZipFile(me, "w") as z:
        z.writestr("modelDescription.xml", xml.replace("CoSimulation", "ModelExchange"))
    sim = CoSimulation(step_size=0.01, stop_time=0.05)
    cases = [
        (lambda: sim.add_fmu("x", tmp_path / "no.fmu"), "no such file or directory"),
        (lambda: sim.add_fmu("x", corrupt_fmu), "cannot read the model description"),
        (lambda: sim.add_fmu("x", empty_fmu), "cannot read the model description"),
        (lambda: sim.add_fmu("x", me), "has no Co-Simulation interface"),
        (lambda: sim.add_fmu("x", p, start_values={"nosuch": 1}), "unknown variable 'nosuch'"),
    ]
    for f, message in cases:
        with pytest.raises(ConfigurationError, match=message):
            f()
    sim.add_fmu("plant", p)
    sim.add_fmu("ctrl", c)
    for f, message in [
        (lambda: sim.add_fmu("plant", p), "already added"),
        (lambda: sim.connect("plant.q1", "ctrl.V1"), "ctrl.V1 cannot be a connection target"),
        (lambda: sim.connect("ctrl.q1", "plant.V1"), "ctrl.q1 cannot be a connection source"),
    ]:
        with pytest.raises(ConfigurationError, match=message):
            f()
    sim.connect("ctrl.V1", "plant.V1")
    with pytest.raises(ConfigurationError, match=r"plant.V1 is already connected"):
        sim.connect("ctrl.V2", "plant.V1")
    for kwargs, message in [
        ({"step_size": 0.0}, "step size 0.0 s must be positive|step_size = 0.0 s: must be > 0"),
        ({"step_size": -0.01}, "step size -0.01 s must be positive|step_size = -0.01 s: must be"),
        ({"start_time": 1.0, "stop_time": 0.5}, "stop_time 0.5 s is before start_time 1.0 s"),
        ({"step_size": 0.003, "stop_time": 0.01}, "not an integer multiple"),
    ]:
        with pytest.raises(ConfigurationError, match=message):
            CoSimulation(**({"step_size": 0.01, "stop_time": 0.05} | kwargs))


# --------------------------------------------------------------------------------------------
# the controller's switches by name (issue 13, item 4)
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("version", [2, 3])
def test_switches_by_name_in_the_master(controller_fmu_paths, version):
    """method = "tustin" is method 0 (was: "expected an integer"); a misspelt name lists the
    choices; the names come from the FMU's own annotation, one per value."""
    from robotfmu._fmu_src.controller.variables import ITEMS
    from robotfmu.master.value_names import read_value_names

    path = controller_fmu_paths[version]
    names = read_value_names(path)
    assert {k: list(v) for k, v in names.items()} == {k: list(v) for k, v in ITEMS.items()}
    assert [names["method"][m] for m in ("tustin", "prewarp", "backward", "matched")] == [
        0,
        1,
        2,
        3,
    ]
    sim = CoSimulation(step_size=0.01, stop_time=0.05)
    sim.add_fmu("c", path, start_values={"method": "tustin", "law": "pid", "delay": 1})
    assert sim.system.specs["c"].start_values == {"method": 0, "law": 1, "delay": 1}
    with pytest.raises(
        ConfigurationError,
        match=r"FMU 'd': start value method = 'tustn': expected an integer or one of "
        r"'tustin' \(0\), 'prewarp' \(1\), 'backward' \(2\), 'matched' \(3\)",
    ):
        sim.add_fmu("d", path, start_values={"method": "tustn"})


def test_switches_by_name_in_export_ssp(capsys, tmp_path, fmu2):
    from robotfmu.ssp import fmpy_parameter_set

    out = tmp_path / "x.ssp"
    argv = ["export-ssp", *fmu2, "--set", "controller.method=matched", "--output-file", str(out)]
    assert main(argv) == 0
    pset = {p.name: p.value for p in fmpy_parameter_set(out).parameters}
    assert pset["controller.method"] == 3
    argv[-3] = "controller.method=tustn"
    assert "controller.method = 'tustn': expected an integer or one of 'tustin' (0)" in (
        _cli_error(capsys, argv)
    )


# --------------------------------------------------------------------------------------------
# issue 13: what a new user meets
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "argv",
    [
        ["design"],
        ["run"],
        ["experiment", "digital"],
        ["experiment", "pid-speed"],
        ["experiment", "backemf"],
        ["experiment", "design-figures"],
    ],
)
def test_same_mistake_same_words_ts(capsys, tmp_path, argv):
    """T_s <= 0 was worded three ways ("T_s (sampling period) = 0.0: must be > 0 [s]",
    "T_s (sampling period, ts) = 0.0 s: ...", ...); now one, naming the option."""
    err = _cli_error(capsys, [*argv, "--step-size", "0", "--out", str(tmp_path / "o")])
    assert err.endswith(": error: --step-size 0.0: must be a finite number > 0 [s]\n"), err


@pytest.mark.parametrize(
    "argv", [["run"], ["experiment", "digital"], ["experiment", "analog"], ["experiment", "paper"]]
)
def test_same_mistake_same_words_t_end(capsys, tmp_path, argv):
    """t_end <= 0: analog said "t_end = 0.0 s: must be > 0", the others "t_end (horizon) ..."."""
    err = _cli_error(capsys, [*argv, "--stop-time", "-1", "--out", str(tmp_path / "o")])
    assert err.endswith(": error: --stop-time -1.0: must be a finite number > 0 [s]\n"), err


def test_errors_name_options_not_internal_names(capsys, tmp_path, a_file, fmu2):
    """out_dir (for --fmu-dir), n_poses, check_horizon, prewarp_omega were internal names; an
    unknown variable said "similar: []"."""
    cases = [
        (["run", "--fmu-dir", str(a_file)], f"{a_file}: Not a directory"),
        (["design", "--poses", "-1"], "--poses -1: must be an integer >= 0"),
        (
            ["experiment", "digital", "--method", "prewarp", "--prewarp-omega", "0"],
            "--prewarp-omega 0.0: must be a finite number > 0 [rad/s]",
        ),
        (
            ["export-ssp", *fmu2, "--set", "controller.xyzzy=1"],
            "controller.xyzzy: unknown variable 'xyzzy' in controller; available: ",
        ),
    ]
    for argv, message in cases:
        err = _cli_error(capsys, [*argv, "--out", str(tmp_path / "o.ssp")])
        assert message in err, err
        for internal in ("out_dir", "n_poses", "check_horizon", "prewarp_omega =", "similar"):
            assert internal not in err, err


@pytest.mark.parametrize(
    "argv",
    [
        ["run", "--step-size", "0.0123"],
        ["experiment", "digital", "--robot", "nosuch"],
        ["design", "--kp", "1", "--kd", "1", "--q-pos", "5"],
        ["build", "--robot", "nosuch"],
    ],
)
def test_failed_command_leaves_no_empty_out_folder(capsys, tmp_path, argv):
    """A failed command left its (empty) --out folder behind (issue 13, item 9)."""
    out = tmp_path / "new" / "out"
    _cli_error(capsys, [*argv, "--out", str(out)])
    assert not (tmp_path / "new").exists()


def test_export_ssp_warns_or_refuses(capsys, tmp_path, plant_fmu_paths, controller_fmu_paths):
    """Accepted without a word before: an FMI 3.0 plant with an FMI 2.0 controller, q_start
    outside the description's joint limits (warnings, the archive is written), a controller
    T_s longer than the run (an error: the arm would never move)."""
    out = tmp_path / "x.ssp"
    argv = ["export-ssp", "--plant", plant_fmu_paths[3], "--controller", controller_fmu_paths[2]]
    assert main([*argv, "--set", "plant.q_start2=5", "--output-file", str(out)]) == 0
    err = capsys.readouterr().err
    assert "robotfmu export-ssp: warning: the plant is FMI 3.0 and the controller FMI 2.0" in err
    assert (
        "warning: plant.q_start is outside the joint limits of puma560 (joint 2: 5 not in "
        "[-0.785398, 3.92699] rad)" in err
    )
    assert out.is_file()
    argv[2] = plant_fmu_paths[2]
    err = _cli_error(capsys, [*argv, "--set", "controller.Ts=1e6", "--output-file", str(out)])
    assert "controller.Ts = 1000000.0 s is longer than the run (stop_time = 3.0 s)" in err
    assert main([*argv, "--output-file", str(out)]) == 0 and capsys.readouterr().err == ""


def test_start_outside_joint_limits_and_a_clock_that_never_ticks(
    plant_fmu_paths, controller_fmu_paths
):
    from robotfmu.closed_loop import reference_inputs_unused
    from robotfmu.control import ControllerConfig
    from robotfmu.description import load_robot
    from robotfmu.joint_limits import JointLimitWarning
    from robotfmu.master import CoSimulationWarning
    from robotfmu.sampled import simulate_sampled
    from robotfmu.ssp import robot_connections

    puma = load_robot("puma560")
    q0 = np.zeros(6)
    q0[2] = -4.0
    with pytest.warns(JointLimitWarning, match=r"joint 3: -4 not in \[-3.92699, 0.785398\]"):
        simulate_sampled(puma, ControllerConfig(), 0.01, 0.02, q0=q0)
    with pytest.warns(CoSimulationWarning, match=r"clock 'sample' has the interval 1e\+06 s"):
        cosimulate(
            {"plant": plant_fmu_paths[3], "controller": controller_fmu_paths[3]},
            robot_connections(6, measured_velocity=True),
            step_size=0.01,
            stop_time=0.05,
            start_values={"controller": {"Ts": 1e6, **reference_inputs_unused(6)}},
        )


def test_experiment_table_says_robot_ts_reference_and_assumed(capsys, tmp_path):
    """`robotfmu experiment ...` tables were headed only "# Results" (issue 13, item 5)."""
    from importlib import resources

    measured = tmp_path / "measured2.toml"  # planar2 with its electrical constants measured
    measured.write_text(
        (resources.files("robotfmu") / "robots" / "planar2.toml")
        .read_text()
        .replace('source = "ASSUMED, chosen for testing', 'source = "measured')
        .replace("assumed = true", "assumed = false")
    )
    for robot, assumed in (("puma560", True), (str(measured), False)):
        argv = ["experiment", "digital", "--engine", "sampled", "--stop-time", "0.05", "--robot"]
        assert main([*argv, robot, "--out", str(tmp_path / "o")]) == 0
        text = (tmp_path / "o" / "results_digital.md").read_text()
        assert text.startswith("# robotfmu experiment digital\n")
        head = text.split("\n\n")[1]
        assert head.startswith("Robot: ") and "T_s = 0.01 s." in head
        assert "Reference: every joint +1 rad in 2 s (quintic) from the start pose" in head
        assert "deg, horizon 0.05 s." in head
        assert "Command: `robotfmu experiment digital --engine sampled --stop-time 0.05" in head
        assert ("Electrical constants (Km, Kb, R, V_max) are ASSUMED values." in head) == assumed
    capsys.readouterr()


def test_progress_line_only_on_a_terminal(tmp_path):
    """Progress inside long stages (issue 13, item 10): the T_s sweep reports its fraction;
    Progress writes it to a terminal and stays silent otherwise."""
    import io

    from robotfmu.description import load_robot
    from robotfmu.experiments.sweeps import ts_sweep
    from robotfmu.progress import Progress

    seen = []
    ts_sweep(
        tmp_path,
        load_robot("planar2"),
        ts_ms=(5, 10),
        methods=("backward",),
        t_end=0.1,
        progress=seen.append,
    )
    assert seen[0] == 0.0 and seen[-1] == 1.0 and seen == sorted(seen) and len(seen) > 10

    class Tty(io.StringIO):
        def isatty(self):
            return True

    for stream, shown in ((Tty(), True), (io.StringIO(), False)):
        p = Progress("T_s sweep", stream, interval=0.0)
        p(0.5, "20 ms")
        p(1.0)
        p.done()
        assert ("\rT_s sweep:  50% 20 ms" in stream.getvalue()) == shown
        assert ("\rT_s sweep: 100%" in stream.getvalue()) == shown
    assert Tty().isatty() and not Progress("x", io.StringIO()).enabled


# --------------------------------------------------------------------------------------------
# issue 22: silent wrong results and traps, the CLI's conventions
# --------------------------------------------------------------------------------------------
def test_version(capsys):
    import robotfmu

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out == f"robotfmu {robotfmu.__version__}\n"


def test_export_ssp_never_overwrites_a_foreign_file(capsys, tmp_path, fmu2):
    """`export-ssp --out FILE` overwrote any file without a word."""
    notes = tmp_path / "notes.ssp"
    notes.write_text("my notes")
    err = _cli_error(capsys, ["export-ssp", *fmu2, "--output-file", str(notes)])
    assert f"{notes} exists and is not an SSP archive: not overwritten" in err
    assert notes.read_text() == "my notes"
    out = tmp_path / "x.ssp"
    assert main(["export-ssp", *fmu2, "--output-file", str(out)]) == 0
    assert capsys.readouterr().out == f"{out}\n"
    assert main(["export-ssp", *fmu2, "--output-file", str(out)]) == 0  # an SSP: replaced
    assert capsys.readouterr().out == f"{out} (replaced the earlier archive)\n"


def test_out_is_a_folder_and_the_old_file_spelling_is_noted(capsys, tmp_path, fmu2):
    """--out was a folder for some commands and a file for others; now always a folder."""
    assert main(["export-ssp", *fmu2, "--out", str(tmp_path / "d")]) == 0
    assert (tmp_path / "d" / "puma560_fmi2.ssp").is_file()
    old = tmp_path / "old.ssp"
    assert main(["export-ssp", *fmu2, "--out", str(old)]) == 0
    err = capsys.readouterr().err
    assert err == (
        f"robotfmu export-ssp: note: --out {old} is deprecated for a file (--out is a folder "
        f"in every command), use --output-file {old}\n"
    )
    assert old.is_file()


def test_design_bad_out_fails_before_the_report(capsys, a_file):
    """`design --out FILE` printed its 87-line report, then failed."""
    assert main(["design", "--out", str(a_file)]) == 2
    out, err = capsys.readouterr()
    assert out == ""  # no report
    assert f"robotfmu design: error: {a_file}: File exists" in err


@pytest.mark.parametrize(
    "argv, old, new",
    [
        (["run"], "--ts", "--step-size"),
        (["experiment", "digital"], "--t-end", "--stop-time"),
        (["design"], "--ts", "--step-size"),
        (["export-ssp"], "--t-end", "--stop-time"),
    ],
)
def test_old_spellings_still_work_with_a_note(capsys, tmp_path, argv, old, new):
    """One vocabulary (fmpy's): --stop-time and --step-size in every command; the old
    spellings still parse, into the same option, with a one-line note."""
    err = _cli_error(capsys, [*argv, old, "0", "--out", str(tmp_path / "o")])
    assert err.startswith(f"robotfmu {argv[0]}: note: {old} is deprecated, use {new}\n"), err
    assert f": error: {new} 0.0: must be a finite number > 0 [s]" in err, err
