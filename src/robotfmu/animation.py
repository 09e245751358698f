"""The arm in motion: a 3-D stick figure of the frames' origins from the forward kinematics
(:func:`robotfmu.dynamics.link_transforms`), actual and reference, written as an animated GIF by
matplotlib (``PillowWriter``; Pillow comes with matplotlib).

- :func:`animate_arm` -- from arrays (time, q, optional q_ref);
- :func:`read_trajectory` / :func:`animate_result` -- from any result CSV: ``robotfmu run``'s
  ``trajectory_<run>.csv``, :meth:`robotfmu.master.Result.to_csv` (``plant.q1`` ...,
  ``controller.q_ref1`` ...) or fmpy's ``write_csv`` (``q1`` ...);
- ``robotfmu animate RESULT.csv [--robot R] [--out RESULT.gif]``.

Frames are subsampled evenly in time to at most ``max_frames`` (the GIF plays in about real
time), so writing stays fast whatever the length of the result.
"""

from __future__ import annotations

import csv
import math
import re
import textwrap
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from robotfmu.description import RobotDescription, load_robot

__all__ = [
    "Trajectory",
    "read_trajectory",
    "arm_points",
    "animate_arm",
    "animate_result",
    "result_robot",
]

_TIME = ("time", "t")
_Q = re.compile(r"^(?:(?P<inst>[A-Za-z_]\w*)\.)?q(?P<j>\d+)$")
_QREF = re.compile(r"^(?:(?P<inst>[A-Za-z_]\w*)\.)?q_ref(?P<j>\d+)$")


@dataclass(frozen=True)
class Trajectory:
    """Joint positions over time: ``t`` (m,) [s], ``q`` (m, n) [rad], ``q_ref`` (m, n) or None;
    ``columns``: the CSV columns they came from (q first)."""

    t: np.ndarray
    q: np.ndarray
    q_ref: np.ndarray | None
    columns: tuple[str, ...]


def _family(header: list[str], pattern: re.Pattern, prefer: str) -> list[int]:
    """Column indices of q1..qn of one instance (``prefer`` first, else the only one)."""
    found: dict[str, dict[int, int]] = {}
    for i, name in enumerate(header):
        m = pattern.match(name)
        if m:
            found.setdefault(m.group("inst") or "", {})[int(m.group("j"))] = i
    if not found:
        return []
    inst = prefer if prefer in found else ("" if "" in found else sorted(found)[0])
    joints = found[inst]
    n = max(joints)
    if sorted(joints) != list(range(1, n + 1)):
        raise ValueError(
            f"joint columns {sorted(header[i] for i in joints.values())} are not numbered 1..{n}"
        )
    return [joints[j] for j in range(1, n + 1)]


def read_trajectory(path: str | Path) -> Trajectory:
    """The time, actual and (if present) reference joint positions of a result CSV; a
    ValueError naming the file says what is missing."""
    path = Path(path)
    with path.open(newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        raise ValueError(f"{path}: empty file, not a result CSV")
    header = [h.strip().strip('"') for h in rows[0]]
    it = next((i for i, h in enumerate(header) if h.lower() in _TIME), None)
    iq = _family(header, _Q, "plant")
    ir = _family(header, _QREF, "controller")
    if it is None or not iq:
        raise ValueError(
            f"{path}: no 'time' column or no joint positions q1.. (plant.q1..): give a result "
            "CSV of `robotfmu run` (trajectory_*.csv) or of robotfmu.master (Result.to_csv); "
            f"its columns are {header[:8]}{' ...' if len(header) > 8 else ''}"
        )
    if ir and len(ir) != len(iq):
        ir = []
    try:
        data = np.array([[float(x) for x in r] for r in rows[1:] if r], dtype=float)
    except ValueError as exc:
        raise ValueError(f"{path}: not a numeric result table ({exc})") from None
    if data.ndim != 2 or data.shape[0] < 1 or data.shape[1] != len(header):
        raise ValueError(f"{path}: rows do not match the header ({len(header)} columns)")
    if not np.all(np.isfinite(data[:, iq])):
        raise ValueError(f"{path}: joint positions are not finite (a diverged run?)")
    return Trajectory(
        t=data[:, it],
        q=data[:, iq],
        q_ref=data[:, ir] if ir else None,
        columns=tuple(header[i] for i in iq + ir),
    )


def arm_points(robot: RobotDescription, q) -> np.ndarray:
    """The stick figure: origins of the frames 0..n in the base frame, (..., n + 1, 3) [m], from
    :func:`robotfmu.dynamics.link_transforms`."""
    from robotfmu.dynamics import link_transforms

    return link_transforms(robot, q)[..., :3, 3]


def _frame_indices(t: np.ndarray, max_frames: int) -> np.ndarray:
    """At most ``max_frames`` rows evenly spaced in time, first and last included."""
    if len(t) <= max_frames:
        return np.arange(len(t))
    targets = np.linspace(t[0], t[-1], max_frames)
    return np.unique(np.clip(np.searchsorted(t, targets), 0, len(t) - 1))


def animate_arm(
    robot: RobotDescription,
    t: np.ndarray,
    q: np.ndarray,
    path: str | Path,
    *,
    q_ref: np.ndarray | None = None,
    title: str = "",
    max_frames: int = 60,
    fps: float | None = None,
    dpi: int = 96,
) -> Path:
    """Write a GIF of the arm following ``q`` (m, n) [rad] at times ``t`` (m,) [s] -- solid,
    with the reference ``q_ref`` as a dashed ghost and both end-point traces -- and return its
    path. ``max_frames``: frames kept (evenly in time); ``fps``: default so that the GIF plays
    in real time (between 2 and 30 frames per second); ``dpi``: 96 gives 576 x 576 px. The
    axes, the reference's end-point trace and the labels are drawn once; each frame redraws only
    the moving lines and the time label over that background (blitting) and goes to Pillow."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from PIL import Image

    t = np.asarray(t, dtype=float)
    q = np.atleast_2d(np.asarray(q, dtype=float))
    if q.shape != (t.size, robot.n):
        raise ValueError(
            f"q has shape {q.shape}: expected ({t.size}, {robot.n}) for {t.size} times and the "
            f"{robot.n} joints of {robot.name}"
        )
    if q_ref is not None:
        q_ref = np.asarray(q_ref, dtype=float)
        if q_ref.shape != q.shape:
            raise ValueError(f"q_ref has shape {q_ref.shape}, q {q.shape}: they must match")
    if isinstance(max_frames, bool) or not isinstance(max_frames, int) or max_frames < 2:
        raise ValueError(f"max_frames = {max_frames!r}: must be an integer >= 2")
    if t.size < 2 or not np.all(np.diff(t) > 0):
        raise ValueError("t must hold at least 2 increasing times")
    idx = _frame_indices(t, max_frames)
    span = float(t[idx[-1]] - t[idx[0]])
    if fps is None:
        fps = min(30.0, max(2.0, (len(idx) - 1) / span)) if span > 0 else 10.0
    if not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"fps = {fps!r}: must be a finite number > 0")
    pts = arm_points(robot, q[idx])  # (frames, n + 1, 3)
    ref = arm_points(robot, q_ref[idx]) if q_ref is not None else None
    allp = (
        pts.reshape(-1, 3) if ref is None else np.vstack([pts.reshape(-1, 3), ref.reshape(-1, 3)])
    )
    centre = 0.5 * (allp.min(axis=0) + allp.max(axis=0))
    half = max(0.5 * float(np.max(allp.max(axis=0) - allp.min(axis=0))), 0.05) * 1.1

    fig = plt.figure(figsize=(6.0, 6.0), dpi=dpi)
    ax = fig.add_subplot(projection="3d")
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x [m]", fontsize=10)
    ax.set_ylabel("y [m]", fontsize=10)
    ax.set_zlabel("z [m]", fontsize=10)
    ax.tick_params(labelsize=8)
    (arm,) = ax.plot([], [], [], "-o", color="C0", lw=3, ms=4, label="actual")
    (trace,) = ax.plot([], [], [], "-", color="C0", lw=0.8, alpha=0.7)
    if ref is not None:
        (ghost,) = ax.plot([], [], [], "--", color="C3", lw=1.5, alpha=0.8, label="reference")
        ax.plot(*ref[:, -1, :].T, ":", color="C3", lw=0.8, alpha=0.7)
    ax.legend(loc="upper right", fontsize=9)
    label = fig.text(0.02, 0.88, "", fontsize=10)
    fig.suptitle(textwrap.fill(title or robot.name, 60), fontsize=11)
    fig.text(
        0.02,
        0.01,
        "stick figure: origins of the frames 0..n (forward kinematics)",
        fontsize=8,
        color="0.4",
    )

    def draw(k: int):
        p = pts[k]
        arm.set_data_3d(p[:, 0], p[:, 1], p[:, 2])
        trace.set_data_3d(pts[: k + 1, -1, 0], pts[: k + 1, -1, 1], pts[: k + 1, -1, 2])
        text = f"t = {t[idx[k]]:.2f} s"
        if ref is not None:
            r = ref[k]
            ghost.set_data_3d(r[:, 0], r[:, 1], r[:, 2])
            e = float(np.max(np.abs(q[idx[k]] - q_ref[idx[k]])))
            text += f"   max |q_ref - q| = {e:.2g} rad"
        label.set_text(text)
        return (arm, trace, label) + ((ghost,) if ref is not None else ())

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        canvas = fig.canvas
        moving = draw(0)
        for artist in moving:
            artist.set_animated(True)
        canvas.draw()  # the background: everything but the moving artists (and ax.M)
        background = canvas.copy_from_bbox(fig.bbox)
        frames, palette = [], None
        for k in range(len(idx)):
            draw(k)
            canvas.restore_region(background)
            for artist in moving:
                (fig if artist is label else ax).draw_artist(artist)
            rgb = Image.frombuffer("RGBA", canvas.get_width_height(), canvas.buffer_rgba())
            rgb = rgb.convert("RGB")
            if palette is None:  # one palette for all frames, from the first (same colours)
                palette = rgb.quantize(colors=64, method=Image.Quantize.FASTOCTREE)
            frames.append(rgb.quantize(palette=palette, dither=Image.Dither.NONE))
        frames[0].save(
            path,
            save_all=True,
            append_images=frames[1:],
            duration=int(round(1000.0 / fps)),
            loop=0,
            optimize=False,
        )
    finally:
        plt.close(fig)
    return path


def result_robot(csv_path: str | Path, robot: RobotDescription | str | None) -> RobotDescription:
    """The robot to draw a result with: the one its run record names (``RESULT.meta.json``,
    :mod:`robotfmu.run_record`) unless ``robot`` is given; a given robot that is not the
    recorded one is a ValueError; without either, the PUMA 560 with a warning."""
    import warnings

    from robotfmu.run_record import read_record, record_path

    rec = read_record(csv_path)
    recorded = rec.get("robot") if rec else None
    if robot is None:
        if recorded is None:
            warnings.warn(
                f"{csv_path} has no run record ({record_path(csv_path).name}) naming its robot: "
                "drawn as puma560; give --robot if it is another arm",
                UserWarning,
                stacklevel=2,
            )
            return load_robot("puma560")
        try:
            return load_robot(recorded)
        except Exception as exc:  # noqa: BLE001 -- any load failure: say what to give
            raise ValueError(
                f"{csv_path} was computed with robot {recorded!r} ({record_path(csv_path).name}), "
                f"which cannot be loaded here ({exc}): give its TOML as --robot"
            ) from None
    desc = load_robot(robot) if isinstance(robot, str) else robot
    if recorded is not None and recorded != desc.name:
        raise ValueError(
            f"{csv_path} was computed with robot {recorded!r} ({record_path(csv_path).name}), "
            f"not {desc.name!r}: leave --robot out or give {recorded}"
        )
    return desc


def animate_result(
    csv_path: str | Path,
    robot: RobotDescription | str | None = None,
    out: str | Path | None = None,
    *,
    max_frames: int = 60,
    fps: float | None = None,
) -> Path:
    """The GIF of a result CSV (see :func:`read_trajectory`), next to it by default
    (``RESULT.gif``); ``robot``: see :func:`result_robot`."""
    robot = result_robot(csv_path, robot)
    traj = read_trajectory(csv_path)
    if traj.q.shape[1] != robot.n:
        raise ValueError(
            f"{csv_path} has {traj.q.shape[1]} joints ({traj.columns[0]} ...), robot "
            f"{robot.name} has {robot.n}: give the robot of the result (--robot)"
        )
    out = Path(out) if out is not None else Path(csv_path).with_suffix(".gif")
    return animate_arm(
        robot,
        traj.t,
        traj.q,
        out,
        q_ref=traj.q_ref,
        title=f"{robot.name}: {Path(csv_path).name}",
        max_frames=max_frames,
        fps=fps,
    )
