"""The arm in motion (robotfmu.animation, `robotfmu animate`): the stick figure is the forward
kinematics, any result CSV is read (robotfmu run's trajectories, the master's Result.to_csv,
fmpy's quoted header), the GIF has the frames asked for, and bad input is refused by name."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from robotfmu import load_robot
from robotfmu.animation import animate_arm, arm_points, read_trajectory
from robotfmu.cli import main
from robotfmu.control import ControllerConfig
from robotfmu.experiments.paper import write_trajectory
from robotfmu.sampled import simulate_batch


@pytest.fixture(scope="module")
def planar2():
    return load_robot("planar2")


@pytest.fixture(scope="module")
def short_run(planar2):
    (res,) = simulate_batch(planar2, [ControllerConfig(method="tustin")], 0.01, 0.3)
    return res


def test_stick_figure_is_the_forward_kinematics(planar2):
    """planar2 (standard DH, a = 1, 0.8 m): joint 2 at (cos q1, sin q1), the tip at
    (cos q1 + 0.8 cos(q1 + q2), sin q1 + 0.8 sin(q1 + q2)), in the z = 0 plane."""
    q = np.array([[0.3, -1.1], [2.0, 0.5]])
    p = arm_points(planar2, q)
    assert p.shape == (2, 3, 3)
    q1, q12 = q[:, 0], q.sum(axis=1)
    np.testing.assert_allclose(p[:, 0], 0.0, atol=1e-15)
    np.testing.assert_allclose(p[:, 1, :2], np.c_[np.cos(q1), np.sin(q1)], atol=1e-14)
    tip = np.c_[np.cos(q1) + 0.8 * np.cos(q12), np.sin(q1) + 0.8 * np.sin(q12)]
    np.testing.assert_allclose(p[:, 2, :2], tip, atol=1e-14)
    np.testing.assert_allclose(p[..., 2], 0.0, atol=1e-15)


def test_animate_a_run_trajectory(tmp_path, planar2, short_run, capsys):
    csv = write_trajectory(tmp_path / "trajectory_tustin.csv", short_run)
    traj = read_trajectory(csv)
    np.testing.assert_array_equal(traj.q, short_run.q)
    np.testing.assert_array_equal(traj.q_ref, short_run.q_ref)
    assert main(["animate", str(csv), "--robot", "planar2", "--frames", "8"]) == 0
    gif = tmp_path / "trajectory_tustin.gif"
    assert capsys.readouterr().out.strip() == str(gif)
    with Image.open(gif) as im:
        assert im.n_frames == 8
        assert im.size[0] >= 300
        # real time: 8 frames over 0.3 s -> 7 intervals of 43 ms (GIF stores 10 ms units)
        assert 30 <= im.info["duration"] <= 50


def test_animate_a_master_result_and_fmpy_csv(tmp_path, planar2, short_run):
    """The master's Result.to_csv names columns plant.q1, controller.q_ref1 (and other
    instances' q too); fmpy's write_csv quotes the header."""
    n = short_run.t.size
    other = np.zeros((n, 2))
    cols = {"time": short_run.t, "controller.q1": other[:, 0], "controller.q2": other[:, 1]}
    cols |= {f"plant.q{j + 1}": short_run.q[:, j] for j in range(2)}
    cols |= {f"controller.q_ref{j + 1}": short_run.q_ref[:, j] for j in range(2)}
    master = tmp_path / "master.csv"
    np.savetxt(
        master,
        np.column_stack(list(cols.values())),
        delimiter=",",
        comments="",
        header=",".join(cols),
        fmt="%.17g",
    )
    traj = read_trajectory(master)
    assert traj.columns == ("plant.q1", "plant.q2", "controller.q_ref1", "controller.q_ref2")
    np.testing.assert_array_equal(traj.q, short_run.q)
    fmpy_csv = tmp_path / "fmpy.csv"
    fmpy_csv.write_text(
        '"time","q1","q2"\n'
        + "\n".join(f"{t},{a},{b}" for t, (a, b) in zip(short_run.t, short_run.q, strict=True))
    )
    traj = read_trajectory(fmpy_csv)
    assert traj.q_ref is None and traj.q.shape == (n, 2)
    gif = animate_arm(planar2, traj.t, traj.q, tmp_path / "x.gif", max_frames=3)
    with Image.open(gif) as im:
        assert im.n_frames == 3


def test_animate_bad_input(tmp_path, capsys, short_run):
    table = tmp_path / "results.csv"
    table.write_text("scenario,engine,joint,max_error_rad\nTustin,FMU,1,0.1\n")
    err = _error(capsys, ["animate", str(table)])
    assert f"{table}: no 'time' column or no joint positions q1.." in err
    csv = write_trajectory(tmp_path / "t.csv", short_run)
    err = _error(capsys, ["animate", str(csv)])  # default robot puma560: 6 joints
    assert (
        "has 2 joints (q1 ...), robot puma560 has 6: give the robot of the result (--robot)" in err
    )
    err = _error(capsys, ["animate", str(csv), "--robot", "planar2", "--frames", "1"])
    assert "--frames 1: must be an integer >= 2" in err
    err = _error(capsys, ["animate", str(tmp_path / "none.csv")])
    assert "none.csv: No such file or directory" in err


def _error(capsys, argv) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "robotfmu animate: error: " in err and "Traceback" not in err
    return err


def test_a_result_records_its_robot_and_animate_picks_it(tmp_path, capsys):
    """Issue 22: a UR5 trajectory without --robot was drawn as a PUMA 560, exit 0, no warning.
    Now the run's record (RESULT.meta.json) names robot, T_s, method and delay."""
    import json

    from robotfmu.experiments.engine import simulate

    res = simulate(
        load_robot("planar2"), ControllerConfig(method="matched", delay=1), 0.01, 0.1,
        engine="sampled",
    )  # fmt: skip
    csv = write_trajectory(tmp_path / "trajectory_x.csv", res)
    rec = json.loads((tmp_path / "trajectory_x.meta.json").read_text())
    assert {k: rec[k] for k in ("robot", "ts", "method", "delay", "t_end")} == {
        "robot": "planar2", "ts": 0.01, "method": "matched", "delay": 1, "t_end": 0.1,
    }  # fmt: skip
    assert main(["animate", str(csv), "--frames", "3"]) == 0  # planar2: 2 joints, no error
    assert capsys.readouterr().err == ""
    err = _error(capsys, ["animate", str(csv), "--robot", "puma560"])
    assert "was computed with robot 'planar2' (trajectory_x.meta.json), not 'puma560'" in err
    (tmp_path / "trajectory_x.meta.json").unlink()
    _error(capsys, ["animate", str(csv)])  # 2 joints drawn as puma560: refused, and said why
    assert main(["animate", str(csv), "--robot", "planar2", "--frames", "3"]) == 0


def test_no_record_is_a_warning(tmp_path, capsys):
    six = tmp_path / "six.csv"
    six.write_text("time," + ",".join(f"q{j}" for j in range(1, 7)) + "\n0" + ",0" * 6
                   + "\n0.1" + ",0.1" * 6 + "\n")  # fmt: skip
    assert main(["animate", str(six), "--frames", "2"]) == 0
    err = capsys.readouterr().err
    assert err == (
        f"robotfmu animate: warning: {six} has no run record (six.meta.json) naming its robot: "
        "drawn as puma560; give --robot if it is another arm\n"
    )


def test_master_result_to_csv_writes_the_record(tmp_path):
    from robotfmu.master.result import Result
    from robotfmu.run_record import read_record, run_record

    r = Result(time=np.array([0.0, 0.01]), values={"plant.q1": np.zeros(2)}, step_size=0.01,
               start_time=0.0, stop_time=0.01, n_ticks=2)  # fmt: skip
    r.to_csv(tmp_path / "r.csv", record=run_record("ur5", 0.01, "backward", 0, 0.01))
    assert read_record(tmp_path / "r.csv")["robot"] == "ur5"
    assert (tmp_path / "r.csv").read_text().splitlines()[0] == "time,plant.q1"
