"""An FMU in --fmu-dir is reused only if it was built from the same description and sources
(its content key, robotfmu.builder.build_info); issue 22: a description with the same name but
another joint count failed with "24 input(s) neither connected..."."""

from __future__ import annotations

import json
import shutil
import zipfile
from pathlib import Path

import pytest

from robotfmu.builder.build_info import BUILD_INFO, read_build_record
from robotfmu.closed_loop import ensure_fmus
from robotfmu.description import load_robot


@pytest.fixture(scope="module")
def planar2_dir(tmp_path_factory, built_fmus):
    """A folder with planar2's FMI 3 pair: copies of the session's builds, which ensure_fmus
    reuses (they are what it would build)."""
    d = tmp_path_factory.mktemp("reuse")
    for kind in ("plant", "controller"):
        src = Path(built_fmus.kind("planar2", kind, (3,))[3])
        shutil.copy(src, d / src.name)
    before = {f.name: f.stat().st_mtime_ns for f in d.iterdir()}
    ensure_fmus(load_robot("planar2"), d, "3.0")
    assert {f.name: f.stat().st_mtime_ns for f in d.iterdir()} == before  # reused, not rebuilt
    return d


def test_the_record_names_robot_kind_version_and_key(planar2_dir):
    plant = planar2_dir / "planar2_plant_fmi3.fmu"
    rec = read_build_record(plant)
    assert rec["robot"] == "planar2" and rec["kind"] == "plant" and rec["fmi_version"] == "3.0"
    assert len(rec["content_key"]) == 64 and "-O3" in rec["cflags"]
    with zipfile.ZipFile(plant) as zf:  # the XML is not where the record is
        assert b"content_key" not in zf.read("modelDescription.xml")


def test_same_interface_reused_other_sources_rebuilt(planar2_dir, recwarn):
    """Values (a heavier arm: a study's payload variant) are set at run time: reused. A record
    whose reuse key is not a build's now (other C sources or variables): rebuilt."""
    robot = load_robot("planar2")
    plant = planar2_dir / "planar2_plant_fmi3.fmu"
    before = plant.stat().st_mtime_ns
    ensure_fmus(robot, planar2_dir, "3.0")
    ensure_fmus(robot.replace(mass=2.0 * robot.mass), planar2_dir, "3.0")
    assert plant.stat().st_mtime_ns == before and not recwarn.list
    rec = read_build_record(plant)
    other = planar2_dir / "other"
    other.mkdir()
    with zipfile.ZipFile(plant) as src, zipfile.ZipFile(other / plant.name, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == BUILD_INFO:
                data = json.dumps({**rec, "reuse_key": "0" * 64}).encode()
            dst.writestr(item, data)
    (other / "planar2_controller_fmi3.fmu").write_bytes(
        (planar2_dir / "planar2_controller_fmi3.fmu").read_bytes()
    )
    with pytest.warns(UserWarning, match=r"planar2_plant_fmi3.fmu is stale: its variables or C "
                      r"sources are not those of a build now .*; rebuilt"):  # fmt: skip
        ensure_fmus(robot, other, "3.0")
    assert read_build_record(other / plant.name)["reuse_key"] == rec["reuse_key"]


def test_an_fmu_without_a_record_is_rebuilt(tmp_path, planar2_dir):
    plant = tmp_path / "planar2_plant_fmi3.fmu"
    with (
        zipfile.ZipFile(planar2_dir / "planar2_plant_fmi3.fmu") as src,
        zipfile.ZipFile(plant, "w") as dst,
    ):
        for item in src.infolist():
            if item.filename != BUILD_INFO:
                dst.writestr(item, src.read(item))
    ctrl = tmp_path / "planar2_controller_fmi3.fmu"
    ctrl.write_bytes((planar2_dir / "planar2_controller_fmi3.fmu").read_bytes())
    with pytest.warns(UserWarning, match="it has no robotfmu build record"):
        ensure_fmus(load_robot("planar2"), tmp_path, "3.0")
    assert json.loads(zipfile.ZipFile(plant).read(BUILD_INFO))["robot"] == "planar2"


def test_same_name_other_joint_count_is_rebuilt(tmp_path, planar2_dir):
    """The issue's case: a six-joint description named like the two-joint FMUs in the folder."""
    from robotfmu.closed_loop import known_names

    for f in planar2_dir.glob("*.fmu"):
        (tmp_path / f.name).write_bytes(f.read_bytes())
    six = load_robot("puma560").replace(name="planar2")
    with pytest.warns(UserWarning, match="is stale"):
        plant, controller = ensure_fmus(six, tmp_path, "3.0")
    assert {"q6", "V6"} <= known_names(plant) and "V6" in known_names(controller)
