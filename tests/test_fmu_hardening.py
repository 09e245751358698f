"""Hardening of both FMUs (issue 9), FMI 3.0 and 2.0: a state restore that trusts nothing, every
doStep bounded in work, and fuzzing of the serialized state and of the FMI call sequence.

Everything that could crash or hang an unhardened FMU runs in a child process under a watchdog
(tests/fmu_isolation.py, scenarios in tests/fmu_scenarios.py), so a failure is reported, not
fatal to the test session. tests/test_sanitizers.py runs this module again on the FMUs built
with -fsanitize=address,undefined.
"""

from __future__ import annotations

import math
import shutil
import struct
import subprocess
import zipfile
import zlib

import pytest
from fmi_helpers import FMICallException, LowLevelFmu, unpack
from fmu_isolation import run_cases, run_scenario
from fmu_scenarios import blob_layout, continuation, fix_crc, prepared

VERSIONS = (2, 3)
WATCHDOG = 60.0  # s: generous; every refusal here is immediate, a hang is minutes or forever


@pytest.fixture(scope="module")
def paths(plant_fmu_paths, controller_fmu_paths):
    return {"plant": plant_fmu_paths, "controller": controller_fmu_paths}


def error_message(fmu: LowLevelFmu, call, *args) -> str:
    n = len(fmu.log)
    with pytest.raises(FMICallException) as exc:
        call(*args)
    assert exc.value.status == 3
    return "\n".join(m for _, m in fmu.log[n:])


def _only(outcome):
    assert outcome.ok, outcome.describe()
    return outcome.result


# ---- 2: FMUState pointers ------------------------------------------------------------------------
@pytest.mark.parametrize("version", VERSIONS)
def test_foreign_fmu_state_pointer_is_refused(paths, tmp_path, version):
    """The plant given the controller's FMUState (and vice versa), or a state of another
    instance, is refused with a message; both instances go on exactly as before."""
    res = _only(
        run_scenario(
            "foreign_state",
            tmp_path,
            WATCHDOG,
            plant=paths["plant"][version],
            controller=paths["controller"][version],
            version=version,
        )
    )
    for label in (
        "plant<-controller",
        "controller<-plant",
        "plant<-other plant instance",
        "free foreign",
        "serialize foreign",
    ):
        assert not res[label]["accepted"], label
        assert "not a state of this instance" in res[label]["message"], res[label]
    assert res["plant continues"] and res["controller continues"]


@pytest.mark.parametrize(
    ("kind", "src", "src_event", "dst", "why"),
    [
        ("controller", 3, True, 2, "serialized by the FMI 3.0 build"),
        ("plant", 2, False, 3, "serialized by the FMI 2.0 build"),
        ("controller", 3, True, 3, "eventModeUsed = true"),
    ],
)
def test_state_of_another_build_is_refused(paths, tmp_path, kind, src, src_event, dst, why):
    """A blob of the other FMI version (same instantiation token), or of an instance with the
    other eventModeUsed, is refused: it would leave the FMU in a mode its build cannot be in."""
    res = _only(
        run_scenario(
            "cross_build_blob",
            tmp_path,
            WATCHDOG,
            src=paths[kind][src],
            dst=paths[kind][dst],
            kind=kind,
            src_event_mode=src_event,
        )
    )
    assert not res["accepted"], res
    assert why in res["message"]


# ---- 1: field checks on a blob with a valid checksum (an attacker's blob) ------------------------
def _blob(fmu: LowLevelFmu) -> bytes:
    return fmu.fmu.serializeFMUState(fmu.fmu.getFMUState())


def _payload_value_offset(blob: bytes, vr: int) -> int:
    """Offset of values[vr] (vr >= 1) in the payload: mode u32, time, start time f64, tick i64,
    pending u8, then values[1..] as f64."""
    return blob_layout(blob)["payload_offset"] + 4 + 8 + 8 + 8 + 1 + 8 * (vr - 1)


def _patched(blob: bytes, offset: int, fmt: str, value) -> bytes:
    b = bytearray(blob)
    struct.pack_into(fmt, b, offset, value)
    return fix_crc(b)


def _refused(fmu: LowLevelFmu, blob: bytes) -> str:
    return error_message(fmu, fmu.fmu.deserializeFMUState, blob)


@pytest.mark.parametrize("version", VERSIONS)
def test_plant_state_fields_are_checked(paths, version):
    f = prepared("plant", paths["plant"][version])
    try:
        blob = _blob(f)
        lay = blob_layout(blob)
        assert lay["identifier"] == "puma560_plant" and lay["fmi"] == version
        ref = continuation("plant", _restored(f, blob), False)
        p0 = lay["payload_offset"]
        cases = {
            "coulomb_friction": (f.vr("coulomb_friction"), 2.0, "coulomb_friction = 2"),
            "enc_counts": (f.vr("enc_counts"), 0.5, "enc_counts = 0.5"),
            "R1": (f.vr("R1"), -1.0, "R1 = -1 is below its minimum"),
            "q1 NaN": (f.vr("q1"), math.nan, "q1 = nan"),
            "h_max": (f.vr("h_max"), 1e-9, "h_max = 1.0000000000000001e-09 is below"),
            "V_max2": (f.vr("V_max2"), 1e300, "V_max2 = 1.0000000000000001e+300 is above"),
        }
        for label, (vr, value, expect) in cases.items():
            msg = _refused(f, _patched(blob, _payload_value_offset(blob, vr), "<d", value))
            assert expect in msg, (label, msg)
        assert "mode 17" in _refused(f, _patched(blob, p0, "<I", 17))
        assert "start time" in _refused(f, _patched(blob, p0 + 12, "<d", 1e300))
        assert "time" in _refused(f, _patched(blob, p0 + 4, "<d", -5.0))
        assert "pending" in _refused(f, _patched(blob, p0 + 28, "<B", 1))
        # the integrator memory at the end of the payload: h, err_old, h_last
        end = len(blob)
        assert "step size" in _refused(f, _patched(blob, end - 24, "<d", -1.0))
        assert "step size" in _refused(f, _patched(blob, end - 24, "<d", 1e-300))
        assert "err_old" in _refused(f, _patched(blob, end - 16, "<d", 1e9))
        # a bad checksum, and a mass matrix that is not positive definite (Jm, m, I all zero is
        # caught already by the parameter check: a singular D needs a crafted x -- not reachable
        # with the PUMA's inertias, so the check is tested through the parameter path)
        bad = bytearray(blob)
        bad[-1] ^= 0x40
        assert "checksum" in _refused(f, bytes(bad))
        # after every refusal the instance is unchanged and goes on exactly as the valid state
        assert continuation("plant", _restored(f, blob), False) == ref
    finally:
        f.free()


def _restored(f: LowLevelFmu, blob: bytes) -> LowLevelFmu:
    f.fmu.setFMUState(f.fmu.deserializeFMUState(blob))
    return f


@pytest.mark.parametrize("version", VERSIONS)
def test_controller_state_fields_are_checked(paths, version):
    f = prepared("controller", paths["controller"][version])
    try:
        blob = _blob(f)
        ref = continuation("controller", _restored(f, blob), False)
        p0 = blob_layout(blob)["payload_offset"]
        tick = struct.unpack_from("<q", blob, p0 + 20)[0]
        assert tick == 3  # the tick at t = 0.03 is pending
        for bad_tick in (tick + 1, tick - 1, -1, 2**62, -(2**63)):
            msg = _refused(f, _patched(blob, p0 + 20, "<q", bad_tick))
            assert f"tick = {bad_tick}" in msg, msg
        msg = _refused(f, _patched(blob, _payload_value_offset(blob, f.vr("Ts")), "<d", 1e-12))
        assert "Ts = 9.9999999999999998e-13 is below its minimum" in msg
        msg = _refused(f, _patched(blob, _payload_value_offset(blob, f.vr("method")), "<d", 7.0))
        assert "method = 7" in msg
        msg = _refused(f, _patched(blob, _payload_value_offset(blob, f.vr("delay")), "<d", 255.0))
        assert "delay = 255" in msg
        msg = _refused(f, _patched(blob, p0 + 4, "<d", 0.0305))
        assert "tick" in msg
        # the discrete state: have_prev is a bool (first model field)
        n_vars = len(f.md.modelVariables)
        if version == 2:
            n_vars += 1  # the FMI 2 XML has no Clock variable; the C table has it
        model0 = _payload_value_offset(blob, n_vars)
        msg = _refused(f, _patched(blob, model0, "<B", 2))
        assert "have_prev = 2" in msg
        msg = _refused(f, _patched(blob, model0 + 1, "<d", math.inf))
        assert "q_prev1 = inf" in msg
        assert continuation("controller", _restored(f, blob), False) == ref
    finally:
        f.free()


# ---- 1: the byte-flip sweep and random corruptions -----------------------------------------------
TARGETS = [
    ("plant", 3, False),
    ("plant", 2, False),
    ("controller", 3, False),
    ("controller", 3, True),
    ("controller", 2, False),
]
TARGET_IDS = [f"{k}-fmi{v}{'-event' if e else ''}" for k, v, e in TARGETS]


@pytest.mark.parametrize(("kind", "version", "event_mode"), TARGETS, ids=TARGET_IDS)
def test_every_byte_of_the_state_blob(paths, tmp_path, kind, version, event_mode):
    """Every byte of a valid state blob XOR 0x01, 0x80 and 0xFF, and 1,000 random corruptions
    of 1-8 bytes: 0 crashes, 0 hangs, each refused with a message or (never here, with the
    checksum) restored to a state that continues exactly as the valid one."""
    spec = dict(
        kind="state",
        fmu=kind,
        path=paths[kind][version],
        event_mode=event_mode,
        masks=[0x01, 0x80, 0xFF],
        random=1000,
        seed=9,
    )
    s = run_cases(spec, tmp_path, timeout=WATCHDOG)
    outcomes = {r["outcome"] for r in s.results.values()}
    print(
        f"\n{kind} FMI {version}{' event mode' if event_mode else ''}: {s.n_cases} cases, "
        f"refused {s.count('outcome', 'refused')}, identical {s.count('outcome', 'identical')}, "
        f"crashes {len(s.crashes)}, hangs {len(s.hangs)}"
    )
    assert not s.crashes, s.crashes
    assert not s.hangs, s.hangs
    assert outcomes <= {"refused", "identical"}, {
        i: r for i, r in s.results.items() if r["outcome"] not in ("refused", "identical")
    }
    assert all(r["has_message"] for r in s.results.values() if r["outcome"] == "refused")
    assert all(r.get("valid_still_identical", True) for r in s.results.values())
    assert len(s.results) == s.n_cases


@pytest.mark.parametrize(("kind", "version", "event_mode"), TARGETS, ids=TARGET_IDS)
def test_state_blob_with_recomputed_checksum(paths, tmp_path, kind, version, event_mode):
    """An attacker's blob: every byte XOR 0xFF and 500 random corruptions, each with the CRC
    recomputed, so only the field checks stand in the way. 0 crashes, 0 hangs; a refusal names
    what is wrong; an accepted blob is a state the FMU could be in: its continuation either
    succeeds with finite outputs or fails with an Error and a message."""
    spec = dict(
        kind="state",
        fmu=kind,
        path=paths[kind][version],
        event_mode=event_mode,
        masks=[0xFF],
        random=500,
        seed=90,
        fix_crc=True,
    )
    s = run_cases(spec, tmp_path, timeout=WATCHDOG)
    counts = {
        o: s.count("outcome", o) for o in ("refused", "identical", "different", "error-after")
    }
    print(f"\n{kind} FMI {version}{' event' if event_mode else ''} (CRC fixed): {counts}")
    assert not s.crashes, s.crashes
    assert not s.hangs, s.hangs
    bad = {
        i: r
        for i, r in s.results.items()
        if not r.get("has_message", True) or r.get("finite") is False
    }
    assert not bad, bad
    assert all(r.get("valid_still_identical", True) for r in s.results.values())
    # every header byte is checked (but the CRC itself, which the attacker recomputes)
    lay = blob_layout(_valid_blob(paths[kind][version], kind, event_mode))
    crc = range(lay["crc_offset"], lay["crc_offset"] + 4)
    header = [i for i in range(lay["payload_offset"]) if i not in crc]
    assert all(s.results[i]["outcome"] == "refused" for i in header)
    assert all(s.results[i]["outcome"] == "identical" for i in crc)
    assert counts["refused"] > len(header) + 50  # and payload fields (bools, Int32, ranges...)


def _valid_blob(path, kind, event_mode):
    f = prepared(kind, path, event_mode=event_mode)
    try:
        return _blob(f)
    finally:
        f.free()


@pytest.mark.parametrize(
    ("kind", "version"), [("plant", 3), ("plant", 2), ("controller", 3), ("controller", 2)]
)
def test_random_fmi_call_sequences(paths, tmp_path, kind, version):
    """Random FMI calls with random arguments (NaN, Inf, out of range, wrong mode, corrupted
    states): no crash, no hang, every Error with a log message, no non-finite value read with
    status OK."""
    spec = dict(
        kind="calls",
        fmu=kind,
        path=paths[kind][version],
        version=version,
        n_seq=30,
        n_calls=60,
        seed=version,
    )
    s = run_cases(spec, tmp_path, timeout=WATCHDOG)
    assert not s.crashes, s.crashes
    assert not s.hangs, s.hangs
    calls = sum(r["calls"] for r in s.results.values())
    errors = sum(r["errors"] for r in s.results.values())
    print(f"\n{kind} FMI {version}: {calls} calls, {errors} refused")
    assert calls == 30 * 60 and errors > 100  # the sequences do exercise the checks
    assert all(r["silent_errors"] == 0 for r in s.results.values())
    assert all(not r["nonfinite_ok"] for r in s.results.values())
    assert all(not r["other"] for r in s.results.values())


# ---- 3: every doStep bounded ---------------------------------------------------------------------
def _calls(outcome):
    return _only(outcome)["calls"]


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("ts", [1e-12, 1e-300, 5e-324])
def test_sample_period_below_its_bound_is_refused(paths, tmp_path, version, ts):
    calls = _calls(
        run_scenario(
            "set_and_step",
            tmp_path,
            WATCHDOG,
            path=paths["controller"][version],
            params={"Ts": ts},
            steps=[[0.0, 0.01]],
        )
    )
    name, var, ok, msg = calls[0]
    assert (name, var, ok) == ("set", "Ts", False)
    assert f"Ts = {ts:.17g} is below its minimum 9.9999999999999995e-07" in msg


@pytest.mark.parametrize("interval", [1e-12, 5e-324])
def test_interval_decimal_below_the_bound_is_refused(paths, tmp_path, interval):
    res = _only(
        run_scenario(
            "set_interval_and_clock",
            tmp_path,
            WATCHDOG,
            path=paths["controller"][3],
            interval=interval,
        )
    )
    assert not res["interval_accepted"]
    assert "below its minimum" in res["message"]


def test_sample_period_bound_is_declared(paths):
    for version in VERSIONS:
        md, _ = unpack(paths["controller"][version])
        ts = next(v for v in md.modelVariables if v.name == "Ts")
        assert float(ts.min) == 1e-6
        md, _ = unpack(paths["plant"][version])
        byname = {v.name: v for v in md.modelVariables}
        assert float(byname["h_max"].min) == 1e-6 and float(byname["h_max"].max) == 10.0
        assert int(byname["max_steps"].start) == 10000
        assert float(byname["V_max1"].min) == 1e-3 and float(byname["V_max1"].max) == 1e6


@pytest.mark.parametrize("version", VERSIONS)
def test_h_max_below_its_bound_is_refused(paths, tmp_path, version):
    calls = _calls(
        run_scenario(
            "set_and_step",
            tmp_path,
            WATCHDOG,
            path=paths["plant"][version],
            params={"h_max": 1e-9},
            steps=[[0.0, 0.01]],
        )
    )
    assert calls[0][:3] == ["set", "h_max", False]
    assert (
        "h_max = 1.0000000000000001e-09 is below its minimum 9.9999999999999995e-07" in calls[0][3]
    )


@pytest.mark.parametrize("kind", ["plant", "controller"])
@pytest.mark.parametrize("version", VERSIONS)
def test_huge_communication_step_is_refused_at_once(paths, tmp_path, kind, version):
    """doStep(0, 1e6): the plant needs >= 1e8 internal steps of h_max = 0.01 (max_steps =
    10000), the controller 1e8 ticks (at most 100000 per doStep): refused before any work."""
    calls = _calls(
        run_scenario(
            "set_and_step",
            tmp_path,
            WATCHDOG,
            path=paths[kind][version],
            params={},
            steps=[[0.0, 1e6]],
        )
    )
    name, _, ok, msg = calls[-1]
    assert name == "doStep" and not ok
    if kind == "plant":
        assert "needs at least 100000000 internal steps" in msg and "max_steps = 10000" in msg
    else:
        assert "100000000 ticks" in msg and "at most 100000" in msg


@pytest.mark.parametrize("version", VERSIONS)
def test_max_steps_caps_the_adaptive_integrator(paths, version):
    """max_steps bounds the attempted steps of one doStep, also when h_max alone would allow
    the step: a 1 s step at rtol 1e-12 with max_steps = 20 fails with a message naming it, and
    the same step in pieces passes."""
    f = LowLevelFmu(paths["plant"][version])
    try:
        f.initialize(max_steps=20, rtol=1e-12, atol=1e-14, h_max=1.0)
        f.set("V2", 20.0)
        msg = error_message(f, f.do_step, 0.0, 1.0)
        assert "too many internal steps" in msg and "max_steps = 20" in msg
    finally:
        f.free()
    f = LowLevelFmu(paths["plant"][version])
    try:
        f.initialize(max_steps=40, h_max=0.01)
        msg = error_message(f, f.do_step, 0.0, 0.5)
        assert "needs at least 50 internal steps" in msg and "max_steps = 40" in msg
        f.do_step(0.0, 0.01)  # refused before any work: the instance goes on
    finally:
        f.free()


# ---- 4: a tiny first step ------------------------------------------------------------------------
@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize(("t0", "tiny"), [(0.0, 1e-16), (0.0, 1e-300), (100.0, 1e-14)])
def test_tiny_first_step_leaves_the_plant_usable(paths, version, t0, tiny):
    """A communication step of 1e-16 s at t = 0 (1e-14 at t = 100) must not leave a step size
    that fails the next normal step: both steps OK, and the state after them equals a run
    without the sliver to the integrator's tolerance."""

    def run(first):
        f = LowLevelFmu(paths["plant"][version])
        try:
            f.initialize(start_time=t0)
            f.set("V2", 10.0)
            t = t0
            if first:
                f.do_step(t, first)
                t += first
            f.do_step(t, t0 + 0.01 - t)
            f.do_step(t0 + 0.01, 0.01)
            return [f.get(f"q{j}") for j in range(1, 7)] + [f.get(f"qd{j}") for j in range(1, 7)]
        finally:
            f.free()

    with_sliver, without = run(tiny), run(None)
    assert max(abs(a - b) for a, b in zip(with_sliver, without, strict=True)) < 1e-7


# ---- 5: outputs that are not finite are an Error -------------------------------------------------
@pytest.mark.parametrize("version", VERSIONS)
def test_huge_initial_velocity_is_an_error_not_nan(paths, version):
    f = LowLevelFmu(paths["plant"][version])
    try:
        f.enter_init()
        f.set("qd_start2", 1e300)
        msg = error_message(f, f.fmu.exitInitializationMode)
        assert "not finite" in msg and "qd_start2 = 1.0000000000000001e+300" in msg
    finally:
        f.free()


# ---- 6: no uninitialised byte in a serialized state (valgrind) -----------------------------------
@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind is not installed")
@pytest.mark.parametrize("kind", ["plant", "controller"])
def test_serialized_state_has_no_uninitialised_bytes(paths, tmp_path, kind):
    from robotfmu.builder.compile import fmi_include_dir

    driver = tmp_path / "driver"
    subprocess.run(
        [
            "gcc",
            "-O0",
            "-g",
            f"-I{fmi_include_dir()}",
            str(__import__("pathlib").Path(__file__).parent / "c" / "state_blob_driver.c"),
            "-o",
            str(driver),
            "-ldl",
        ],
        check=True,
    )
    md, _ = unpack(paths[kind][3])
    with zipfile.ZipFile(paths[kind][3]) as z:
        so = tmp_path / "fmu.so"
        so.write_bytes(z.read(f"binaries/x86_64-linux/{md.coSimulation.modelIdentifier}.so"))
    out = tmp_path / "blob.bin"
    proc = subprocess.run(
        ["valgrind", "--error-exitcode=99", "-q", str(driver), str(so), md.guid, str(out)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "uninitialised" not in proc.stderr
    assert out.stat().st_size > 1000


# ---- issue 19: FMI 2 messages are data, never a format string ------------------------------------
PRINTF_TRAPS = ("{%s%n%p%p%p}", "inst%s%n%s%n%p", "%s%n%p%x%s%n")


def test_fmi2_messages_reach_a_formatting_logger_as_text(paths, tmp_path):
    """fmi2CallbackLogger's message is a printf format (fmpy's logger proxy formats it): a `%`
    the FMU echoes from the importer's GUID, instance name or log category must arrive as
    text. Before the fix `%n` made the child die with SIGSEGV and `%p` printed stack words."""
    guid, name, category = PRINTF_TRAPS
    for kind in ("plant", "controller"):
        res = _only(
            run_scenario(
                "fmi2_printf_logger",
                tmp_path,
                WATCHDOG,
                path=paths[kind][2],
                token=guid,
                instance=name,
                category=category,
            )
        )
        assert not res["bad_guid_instantiated"]
        assert len(res["guid"]) == 1 and f"GUID '{guid}' does not match" in res["guid"][0]
        unknown, foreign = res["instance"]
        assert f"unknown log category '{category}'" in unknown, unknown
        assert f"is not a state of this instance ({name} of FMU" in foreign, foreign
        assert "0x1234 is not a state" in foreign  # the FMU's own %p: formatted once, in the FMU


# ---- issue 19: a crafted blob per refusal reason of the clock fields, the CRC's coverage ---------
# payload offsets: mode u32 (0), time f64 (4), start time f64 (12), tick i64 (20), pending u8 (28)
REASONS = {
    # (event_mode, {offset: (fmt, value)}, the reason the message must give)
    "pending in Step mode": (True, {0: ("<I", 3)}, "(a tick is pending in Step mode)"),
    "committed after now (event)": (
        True,
        {20: ("<q", 5), 28: ("<B", 0)},
        "(a tick after the current time is committed)",
    ),
    "committed after now (internal)": (
        False,
        {20: ("<q", 5)},
        "(a tick after the current time is committed)",
    ),
    "pending off now": (False, {20: ("<q", 4)}, "(the pending tick is not at the current time)"),
    "pending off now (event)": (
        True,
        {20: ("<q", 2)},
        "(the pending tick is not at the current time)",
    ),
    "tick now not pending": (
        False,
        {28: ("<B", 0)},
        "(internal sampling leaves the tick at the current time pending)",
    ),
    "tick before initialization": (
        False,
        {0: ("<I", 1), 4: ("<d", 0.0)},
        "(before initialization there is no tick)",
    ),
    "pending before initialization": (
        False,
        {0: ("<I", 1), 4: ("<d", 0.0), 20: ("<q", 0)},
        "(before initialization there is no tick)",
    ),
    "Event mode without event mode": (
        False,
        {0: ("<I", 2)},
        "Event mode in an instance with eventModeUsed = false",
    ),
    "Initialization mode off the start": (
        False,
        {0: ("<I", 1)},
        "time = 0.029999999999999999 differs from the start time 0 in Initialization mode",
    ),
    "Instantiated mode at t > 0": (
        False,
        {0: ("<I", 0)},
        "time = 0.029999999999999999, start time = 0 in Instantiated mode",
    ),
}


@pytest.mark.parametrize(
    ("version", "reason"),
    [(v, r) for r, (event, _, _) in REASONS.items() for v in VERSIONS if v == 3 or not event],
)
def test_each_clock_refusal_reason_has_its_blob(paths, version, reason):
    """The controller's state at t = 0.03 (tick 3 pending, in Event mode with event mode) with
    the clock fields changed and the CRC recomputed: each inconsistency is refused for its
    own reason. Without the Step-mode check the blob is accepted and the next doStep steps on
    from a tick never committed; without the committed-tick check it fails later, at
    fmi3SetClock, with a message that blames the importer ("already ticked")."""
    event_mode, patch, why = REASONS[reason]  # (FMI 2 has no event mode)
    f = prepared("controller", paths["controller"][version], event_mode=event_mode)
    try:
        blob = bytearray(_blob(f))
        p0 = blob_layout(bytes(blob))["payload_offset"]
        assert struct.unpack_from("<IddqB", blob, p0) == (2 if event_mode else 3, 0.03, 0, 3, 1)
        for off, (fmt, value) in patch.items():
            struct.pack_into(fmt, blob, p0 + off, value)
        msg = _refused(f, fix_crc(blob))
        assert "serialized state refused: " in msg and why in msg, msg
    finally:
        f.free()


def test_plant_has_no_tick(paths):
    f = prepared("plant", paths["plant"][3])
    try:
        blob = _blob(f)
        p0 = blob_layout(blob)["payload_offset"]
        msg = _refused(f, _patched(blob, p0 + 20, "<q", 1))
        assert "tick = 1, sample_pending = 0 in an FMU without a sample clock" in msg
    finally:
        f.free()


@pytest.mark.parametrize(("kind", "version", "event_mode"), TARGETS, ids=TARGET_IDS)
def test_crc_covers_the_whole_payload(paths, kind, version, event_mode):
    """The stored CRC is zlib's CRC-32 of exactly the payload (computed here independently),
    and a flip of the payload's first or last byte is refused by the checksum, not by a field
    check that happens to catch it."""
    blob = _valid_blob(paths[kind][version], kind, event_mode)
    lay = blob_layout(blob)
    payload = blob[lay["payload_offset"] :]
    assert len(payload) == lay["payload_size"]
    assert struct.unpack_from("<I", blob, lay["crc_offset"])[0] == zlib.crc32(payload)
    f = prepared(kind, paths[kind][version], event_mode=event_mode)
    try:
        for i in (lay["payload_offset"], len(blob) - 1):
            for mask in (0x01, 0x80):
                bad = bytearray(blob)
                bad[i] ^= mask
                assert "checksum (CRC-32)" in _refused(f, bytes(bad)), (i, mask)
        _restored(f, blob)  # the valid blob is still accepted
    finally:
        f.free()
