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
