"""`robotfmu info FMU` and `robotfmu simulate`: the commands a user of fmpy expects (issue 22)."""

from __future__ import annotations

import zipfile

from robotfmu.cli import main


def _info(capsys, path) -> str:
    assert main(["info", str(path)]) == 0
    return capsys.readouterr().out


def test_info_of_the_clocked_controller(capsys, controller_fmu_paths):
    out = _info(capsys, controller_fmu_paths[3])
    assert "FMI 3.0 Co-Simulation, model 'puma560_controller'" in out
    assert "    x86_64-linux: puma560_controller.so\n" in out
    assert "  build: robot puma560, kind controller, by robotfmu " in out
    assert "  clocks:\n    sample (input, interval fixed)\n" in out
    # q, qd and the three external references of 6 joints
    assert f"  input variables ({6 * 5}):\n" in out
    assert "    q1: Float64 = 0.0 [rad]  sampled position of joint 1\n" in out


def test_info_of_the_fmi2_plant_lists_every_platform(capsys, tmp_path, plant_fmu_paths):
    out = _info(capsys, plant_fmu_paths[2])
    assert "FMI 2.0" in out and "  clocks: none\n" in out and "    linux64: puma560_plant.so" in out
    more = tmp_path / "more.fmu"
    with zipfile.ZipFile(plant_fmu_paths[2]) as src, zipfile.ZipFile(more, "w") as dst:
        for item in src.infolist():
            if not item.filename.startswith("documentation/"):
                dst.writestr(item, src.read(item))
        dst.writestr("binaries/win64/puma560_plant.dll", b"MZ")
    out = _info(capsys, more)
    assert "    linux64: puma560_plant.so\n    win64: puma560_plant.dll\n" in out
    assert "  build: no robotfmu build record (documentation/robotfmu_build.json)\n" in out


def test_info_of_a_non_fmu(capsys, tmp_path):
    bad = tmp_path / "x.fmu"
    bad.write_text("no zip")
    assert main(["info", str(bad)]) == 2
    err = capsys.readouterr().err
    assert f"robotfmu info: error: FMU 'x.fmu': cannot read the model description of {bad}" in err
    assert "Traceback" not in err


def test_simulate_an_ssp_equals_fmpy_ssp(capsys, tmp_path, plant_fmu_paths, controller_fmu_paths):
    """`robotfmu simulate SSP` on the master against fmpy.ssp.simulate_ssp (another master):
    with the exported delay of 1 sample both compute the same run (docs/using-the-fmus.md);
    fmpy labels row i with t_i but holds q(t_{i+1})."""
    import json

    import numpy as np
    from fmpy.ssp.simulation import simulate_ssp

    from robotfmu import ssp
    from robotfmu.master.result import Result

    arch = tmp_path / "p.ssp"
    argv = ["export-ssp", "--plant", plant_fmu_paths[2], "--controller", controller_fmu_paths[2]]
    assert main([*argv, "--output-file", str(arch), "--stop-time", "0.5"]) == 0
    out = tmp_path / "r.csv"
    assert main(["simulate", str(arch), "--output-file", str(out)]) == 0
    assert capsys.readouterr().err == ""
    ours = Result.from_csv(out)
    ex = ssp.read_experiment(arch)
    ref = simulate_ssp(str(arch), stop_time=ex.stop_time, step_size=ex.step_size,
                       parameter_set=ssp.fmpy_parameter_set(arch))  # fmt: skip
    for j in range(1, 7):
        np.testing.assert_allclose(ours[f"plant.q{j}"][1:], ref[f"plant.q{j}"], atol=1e-12)
    assert abs(ours["plant.q1"][-1] - ours["plant.q1"][0]) > 0.05  # the arm moved
    rec = json.loads((tmp_path / "r.meta.json").read_text())
    assert (rec["robot"], rec["ts"], rec["delay"], rec["t_end"]) == ("puma560", 0.01, 1, 0.5)
    # a start value as fmpy spells it changes the run
    starts = ["--start-values", "controller.delay", "0", "controller.Kp", "100"]
    assert main(["simulate", str(arch), "--output-file", str(out), *starts]) == 0
    assert abs(Result.from_csv(out)["plant.q1"][-1] - ours["plant.q1"][-1]) > 1e-3


def test_simulate_bad_start_values(capsys, tmp_path, plant_fmu_paths):
    for extra, message in (
        (["--start-values", "q_start1"], "--start-values q_start1: expected NAME VALUE pairs"),
        (["--start-values", "nosuch", "1"], "nosuch"),
    ):
        assert main(["simulate", plant_fmu_paths[3], "--stop-time", "0.01",
                     "--output-file", str(tmp_path / "x.csv"), *extra]) == 2  # fmt: skip
        err = capsys.readouterr().err
        assert "robotfmu simulate: error: " in err and message in err, err


def test_info_of_an_extracted_fmu(capsys, tmp_path, plant_fmu_paths):
    with zipfile.ZipFile(plant_fmu_paths[3]) as zf:
        zf.extractall(tmp_path / "x")
    out = _info(capsys, tmp_path / "x")
    assert "    x86_64-linux: puma560_plant.so\n" in out
    assert "  build: robot puma560, kind plant, by robotfmu " in out
