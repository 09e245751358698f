"""FMU scenarios run in a child process by tests/fmu_isolation.py (they may crash or hang an
unhardened FMU): ``python fmu_scenarios.py scenario SPEC.json`` runs one function and prints
``RESULT <json>``; ``python fmu_scenarios.py series SPEC.json START`` runs cases START... of a
series, printing ``N <count>`` once, then ``B <i>`` before and ``R <i> <json>`` after each case.

Series:
- ``state``: one valid serialized state of an FMU, then every byte XOR each mask (and
  ``random`` corruptions of 1-8 bytes, seeded), optionally with the blob's CRC-32 recomputed
  (``fix_crc``: an attacker's blob, which only the field checks can refuse). Per case: refused
  (with a message?), or accepted and the continuation compared bit for bit with the valid one.
- ``calls``: random FMI call sequences with random arguments (seeded per case).
"""

from __future__ import annotations

import json
import math
import random
import struct
import sys
import zlib
from pathlib import Path

from fmi_helpers import FMICallException, LowLevelFmu

# ---- the serialized state layout (docs/using-the-fmus.md, "FMU state") -------------------------
MAGIC = b"RFMUSTAT"


def blob_layout(blob: bytes) -> dict:
    """Offsets of the header fields of a serialized state (raises ValueError if not one)."""
    if blob[:8] != MAGIC:
        raise ValueError("not a robotfmu state blob (magic)")
    off = 8
    layout, fmi, flags, id_len = struct.unpack_from("<IIII", blob, off)
    off += 16
    ident = blob[off : off + id_len].decode()
    off += id_len
    (tok_len,) = struct.unpack_from("<I", blob, off)
    off += 4
    token = blob[off : off + tok_len].decode()
    off += tok_len
    (payload_size,) = struct.unpack_from("<Q", blob, off)
    off += 8
    crc_offset = off
    off += 4
    return dict(
        layout=layout,
        fmi=fmi,
        flags=flags,
        identifier=ident,
        token=token,
        payload_size=payload_size,
        crc_offset=crc_offset,
        payload_offset=off,
    )


def fix_crc(blob: bytes | bytearray) -> bytes:
    """The blob with its CRC-32 recomputed over the payload (as an attacker would)."""
    b = bytearray(blob)
    try:
        lay = blob_layout(bytes(b))
    except (ValueError, struct.error, UnicodeDecodeError):
        return bytes(b)
    start = lay["payload_offset"]
    crc = zlib.crc32(bytes(b[start:])) & 0xFFFFFFFF
    struct.pack_into("<I", b, lay["crc_offset"], crc)
    return bytes(b)


# ---- helpers ------------------------------------------------------------------------------------
def _new_messages(fmu: LowLevelFmu, n0: int) -> str:
    return "\n".join(m for _, m in fmu.log[n0:])


def _attempt(fmu: LowLevelFmu, call, *args):
    """(ok, value, messages logged by the call)."""
    n0 = len(fmu.log)
    try:
        value = call(*args)
    except FMICallException as exc:
        return False, exc.status, _new_messages(fmu, n0)
    return True, value, _new_messages(fmu, n0)


def _hex(values) -> list[str]:
    return [float(v).hex() for v in values]


def _outputs(fmu: LowLevelFmu) -> list[str]:
    names = [v.name for v in fmu.md.modelVariables if v.causality == "output"]
    return names


PLANT_V = [4.0, -3.0, 2.0, 1.0, 0.5, -1.0]


def prepared(kind: str, path: str, event_mode: bool = False, **params) -> LowLevelFmu:
    """An instance run to t = 0.03 with nontrivial inputs (the state a sweep corrupts)."""
    f = LowLevelFmu(path, event_mode=event_mode)
    f.initialize(**params)
    n = sum(1 for v in f.md.modelVariables if v.name.startswith("q_start")) or 6
    if kind == "plant":
        for j in range(n):
            f.set(f"V{j + 1}", PLANT_V[j % 6])
        for k in range(3):
            f.do_step(0.01 * k, 0.01)
    else:
        n = sum(1 for v in f.md.modelVariables if v.name.startswith("ref_goal"))
        for k in range(4):
            t = 0.01 * k
            if event_mode:
                if k > 0:
                    f.fmu.enterEventMode()
                f.fmu.setClock([f.vr("sample")], [True])
            for j in range(n):
                f.set(f"q{j + 1}", 0.01 * (k + 1) * (j + 1))
            if k == 3:
                break  # leave the tick at 0.03 pending, inputs set, not evaluated
            f.get("V1")
            if event_mode:
                f.fmu.updateDiscreteStates()
                f.fmu.enterStepMode()
            f.do_step(t, 0.01)
    return f


def continuation(kind: str, f: LowLevelFmu, event_mode: bool) -> list[str]:
    """What follows the state of :func:`prepared`: steps and every output, as float hex."""
    outs = _outputs(f)
    if kind == "plant":
        f.do_step(0.03, 0.01)
        return _hex([f.get(n) for n in [*outs, "time"]])
    if event_mode:
        first = [f.get(n) for n in outs]
        f.fmu.updateDiscreteStates()
        f.fmu.enterStepMode()
        f.do_step(0.03, 0.01)
        f.fmu.enterEventMode()
        f.fmu.setClock([f.vr("sample")], [True])
        return _hex(first + [f.get(n) for n in outs])
    f.do_step(0.03, 0.03)  # commits 0.03, ticks 0.04 and 0.05 inside, 0.06 pending
    return _hex([f.get(n) for n in [*outs, "time"]])


def _state_api(f: LowLevelFmu):
    return f.fmu.getFMUState, f.fmu.setFMUState, f.fmu.freeFMUState


# ---- single scenarios ---------------------------------------------------------------------------
def foreign_state(plant: str, controller: str, version: int) -> dict:
    """The plant given the controller's FMUState and vice versa, and a state of another instance
    of the same FMU: each must be refused with a message, the instance still usable."""
    out: dict = {}
    p = prepared("plant", plant)
    c = prepared("controller", controller)
    p2 = prepared("plant", plant)
    sp = p.fmu.getFMUState()
    sc = c.fmu.getFMUState()
    sp2 = p2.fmu.getFMUState()
    for label, fmu, state in (("plant<-controller", p, sc), ("controller<-plant", c, sp)):
        ok, _, msg = _attempt(fmu, fmu.fmu.setFMUState, state)
        out[label] = {"accepted": ok, "message": msg}
    ok, _, msg = _attempt(p, p.fmu.setFMUState, sp2)
    out["plant<-other plant instance"] = {"accepted": ok, "message": msg}
    ok, _, msg = _attempt(p, p.fmu.freeFMUState, sc)
    out["free foreign"] = {"accepted": ok, "message": msg}
    ok, _, msg = _attempt(p, p.fmu.serializeFMUState, sc)
    out["serialize foreign"] = {"accepted": ok, "message": msg}
    # still usable: the same continuation as a fresh prepared instance
    out["plant continues"] = continuation("plant", p, False) == continuation(
        "plant", prepared("plant", plant), False
    )
    out["controller continues"] = continuation("controller", c, False) == continuation(
        "controller", prepared("controller", controller), False
    )
    return out


def cross_build_blob(src: str, dst: str, kind: str, src_event_mode: bool) -> dict:
    """A state serialized by one build (FMI version, event mode) deserialized by another."""
    a = prepared(kind, src, event_mode=src_event_mode)
    blob = a.fmu.serializeFMUState(a.fmu.getFMUState())
    b = prepared(kind, dst)
    ok, state, msg = _attempt(b, b.fmu.deserializeFMUState, blob)
    res = {"accepted": ok, "message": msg}
    if ok:
        ok2, _, msg2 = _attempt(b, b.fmu.setFMUState, state)
        res["set_accepted"] = ok2
        try:
            res["continues"] = bool(continuation(kind, b, False))
        except FMICallException:
            res["continues"] = False
            res["message_after"] = _new_messages(b, 0)[-500:]
    return res


def set_and_step(path: str, params: dict, steps: list, event_mode: bool = False) -> dict:
    """Set ``params`` in Initialization Mode, exit, then doStep(t, h) for each (t, h); report
    every call's outcome and messages (stops at the first refusal)."""
    f = LowLevelFmu(path, event_mode=event_mode)
    res: dict = {"calls": []}
    f.enter_init()
    for name, value in params.items():
        ok, _, msg = _attempt(f, f.set, name, value)
        res["calls"].append(["set", name, ok, msg])
        if not ok:
            return res
    ok, _, msg = _attempt(f, f.fmu.exitInitializationMode)
    res["calls"].append(["exit", "", ok, msg])
    if not ok:
        return res
    for t, h in steps:
        ok, _, msg = _attempt(f, f.do_step, t, h)
        res["calls"].append(["doStep", [t, h], ok, msg])
        if not ok:
            break
    outs = _outputs(f)
    ok, vals, msg = _attempt(f, lambda: [f.get(n) for n in outs])
    res["outputs_ok"] = ok
    res["outputs_finite"] = bool(ok and all(math.isfinite(v) for v in vals))
    res["outputs_message"] = msg
    return res


def set_interval_and_clock(path: str, interval: float) -> dict:
    """FMI 3 controller with event mode: fmi3SetIntervalDecimal(interval), exit, setClock."""
    from fmpy.fmi3 import fmi3Float64, fmi3ValueReference

    f = LowLevelFmu(path, event_mode=True)
    f.enter_init()
    vr = (fmi3ValueReference * 1)(f.vr("sample"))
    ok, _, msg = _attempt(f, f.fmu.setIntervalDecimal, vr, (fmi3Float64 * 1)(interval))
    res = {"interval_accepted": ok, "message": msg}
    if ok:
        ok, _, msg = _attempt(f, f.fmu.exitInitializationMode)
        res["exit"] = [ok, msg]
        if ok:
            ok, _, msg = _attempt(f, f.fmu.setClock, [f.vr("sample")], [True])
            res["setClock"] = [ok, msg]
    return res


def fmi2_printf_logger(path: str, token: str, instance: str, category: str) -> dict:
    """The FMI 2 build with an importer whose logger formats the message printf-style (fmpy's
    logger proxy, as fmpy.simulate_fmu and the master use): a GUID, an instance name and a log
    category that contain printf directives, each echoed in an error message. Returns every
    message as the importer's logger received it (after its formatting)."""
    from ctypes import byref, c_void_p

    from fmi_helpers import unpack
    from fmpy import calloc, free
    from fmpy.fmi2 import (
        FMU2Slave,
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
    )
    from fmpy.logging import addLoggerProxy

    messages: list[str] = []

    def log(env, instance_name, status, cat, message):
        messages.append(message.decode("utf-8", "replace"))

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(log)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    addLoggerProxy(byref(cb))  # the logger now sees vsnprintf(message, ...)
    md, unzip = unpack(path)
    kw = dict(unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier)
    out: dict = {}
    bad = FMU2Slave(guid=token, instanceName="plain", **kw)
    try:
        bad.instantiate(callbacks=cb)
        out["bad_guid_instantiated"] = True
    except Exception:
        out["bad_guid_instantiated"] = False
    out["guid"] = list(messages)
    del messages[:]
    fmu = FMU2Slave(guid=md.guid, instanceName=instance, **kw)
    fmu.instantiate(callbacks=cb)
    for call, args in (
        (fmu.setDebugLogging, (True, [category] * 16)),
        (fmu.setFMUState, (c_void_p(0x1234),)),
    ):
        try:
            call(*args)
        except FMICallException:
            pass
    out["instance"] = list(messages)
    fmu.freeInstance()
    return out


SCENARIOS = {
    "fmi2_printf_logger": fmi2_printf_logger,
    "foreign_state": foreign_state,
    "cross_build_blob": cross_build_blob,
    "set_and_step": set_and_step,
    "set_interval_and_clock": set_interval_and_clock,
}


# ---- series: state corruption sweep -------------------------------------------------------------
class StateSeries:
    def __init__(self, spec: dict):
        self.spec = spec
        self.kind = spec["fmu"]
        self.event_mode = bool(spec.get("event_mode", False))
        src = prepared(self.kind, spec["path"], event_mode=self.event_mode)
        self.blob = src.fmu.serializeFMUState(src.fmu.getFMUState())
        src.free()
        self.fmu = prepared(self.kind, spec["path"], event_mode=self.event_mode)
        self.reference = self._continue_from(self.blob)
        assert self.reference["outcome"] == "identical-candidate", self.reference
        self.ref_outputs = self.reference["outputs"]
        self.cases = self._cases()

    def _cases(self) -> list[tuple]:
        cases: list[tuple] = []
        for mask in self.spec.get("masks", []):
            cases += [("flip", i, mask) for i in range(len(self.blob))]
        rng = random.Random(self.spec.get("seed", 0))
        for _ in range(self.spec.get("random", 0)):
            k = rng.randint(1, 8)
            pos = sorted(rng.sample(range(len(self.blob)), k))
            cases.append(("random", pos, [rng.randrange(1, 256) for _ in pos]))
        return cases

    def mutated(self, case) -> bytes:
        b = bytearray(self.blob)
        if case[0] == "flip":
            b[case[1]] ^= case[2]
        else:
            for p, m in zip(case[1], case[2], strict=True):
                b[p] ^= m
        return fix_crc(b) if self.spec.get("fix_crc") else bytes(b)

    def _continue_from(self, blob: bytes) -> dict:
        f = self.fmu
        ok, state, msg = _attempt(f, f.fmu.deserializeFMUState, blob)
        if not ok:
            return {"outcome": "refused", "message": msg[:300], "has_message": bool(msg)}
        try:
            ok, _, msg = _attempt(f, f.fmu.setFMUState, state)
            if not ok:
                return {"outcome": "refused-at-set", "message": msg[:300], "has_message": True}
            n0 = len(f.log)
            try:
                outs = continuation(self.kind, f, self.event_mode)
            except FMICallException:
                msg = _new_messages(f, n0)
                return {"outcome": "error-after", "message": msg[:300], "has_message": bool(msg)}
            finite = all(math.isfinite(float.fromhex(x)) for x in outs)
            return {"outcome": "identical-candidate", "outputs": outs, "finite": finite}
        finally:
            f.fmu.freeFMUState(state)

    def run(self, i: int) -> dict:
        rec = self._continue_from(self.mutated(self.cases[i]))
        if rec["outcome"] == "identical-candidate":
            same = rec.pop("outputs") == self.ref_outputs
            rec["outcome"] = "identical" if same else "different"
        # the instance must stay usable after a refusal: every 97th case re-check the valid state
        if i % 97 == 0:
            again = self._continue_from(self.blob)
            rec["valid_still_identical"] = again.get("outputs") == self.ref_outputs
        return rec


# ---- series: random FMI call sequences -----------------------------------------------------------
_CATEGORIES = [[], ["logStatusWarning"], ["logStatusDiscard"], ["nonsense"]]
_SPECIAL = [0.0, -0.0, 1.0, -1.0, 1e300, -1e300, 5e-324, 1e-12, math.nan, math.inf, -math.inf]


class CallSeries:
    def __init__(self, spec: dict):
        self.spec = spec
        self.cases = list(range(spec["n_seq"]))

    def _value(self, rng: random.Random, v):
        t = v.type
        if t in ("Integer", "Int32", "Enumeration"):
            return rng.choice([-1, 0, 1, 2, 3, 7, 2**31 - 1, -(2**31), rng.randint(-100, 100)])
        if t == "Boolean":
            return rng.choice([True, False])
        start = float(v.start) if v.start not in (None, "") else 0.0
        pick = rng.random()
        if pick < 0.4:
            return start * rng.uniform(0.5, 2.0)
        if pick < 0.55 and v.min not in (None, ""):
            return float(v.min)
        if pick < 0.6 and v.max not in (None, ""):
            return float(v.max)
        if pick < 0.8:
            return rng.choice(_SPECIAL)
        return rng.gauss(0.0, 10.0 ** rng.randint(-3, 6))

    def run(self, i: int) -> dict:
        spec = self.spec
        rng = random.Random(spec.get("seed", 0) * 100003 + i)
        event_mode = spec.get("version") == 3 and rng.random() < 0.5 and spec["fmu"] != "plant"
        f = LowLevelFmu(spec["path"], event_mode=event_mode, early_return=rng.random() < 0.5)
        v3 = f.version == 3
        api = f.fmu
        variables = [v for v in f.md.modelVariables if v.type != "Clock"]
        clocks = [v.valueReference for v in f.md.modelVariables if v.type == "Clock"]
        states: list = []
        t = 0.0
        rec = {"calls": 0, "errors": 0, "silent_errors": 0, "nonfinite_ok": [], "other": []}

        def do_step():
            nonlocal t
            h = rng.choice([0.01, 0.01, 0.005, 0.025, 1e-16, 0.3, -0.01, 0.0, math.nan, 1e6])
            tt = t if rng.random() < 0.8 else rng.choice([t + 0.01, -1.0, math.inf, t - 1e-3])
            api.doStep(tt, h)
            if math.isfinite(h) and h > 0:
                t = tt + h

        def set_some():
            vs = rng.sample(variables, rng.randint(1, 3))
            for v in vs:
                f.set(v.name, self._value(rng, v))

        def get_some():
            vs = rng.sample(variables, rng.randint(1, 4))
            for v in vs:
                x = f.get(v.name)
                if isinstance(x, float) and not math.isfinite(x):
                    rec["nonfinite_ok"].append(v.name)

        def enter_init():
            nonlocal t
            t0 = rng.choice([0.0, 0.0, 1.5, -2.0, 1e300, math.nan, 100.0])
            f.enter_init(t0)
            t = t0

        def reset():
            nonlocal t
            api.reset()
            t = 0.0

        def get_state():
            states.append(api.getFMUState())

        def set_state():
            if states:
                api.setFMUState(rng.choice(states))

        def free_state():
            if states:
                api.freeFMUState(states.pop(rng.randrange(len(states))))

        def round_trip():
            if states:
                blob = bytearray(api.serializeFMUState(rng.choice(states)))
                if rng.random() < 0.5:
                    for _ in range(rng.randint(1, 4)):
                        blob[rng.randrange(len(blob))] ^= rng.randrange(1, 256)
                    if rng.random() < 0.5:
                        blob = bytearray(fix_crc(blob))
                states.append(api.deserializeFMUState(bytes(blob)))

        actions = [
            (set_some, 6),
            (get_some, 6),
            (do_step, 8),
            (enter_init, 1),
            (lambda: api.exitInitializationMode(), 2),
            (lambda: api.terminate(), 0.5),
            (reset, 0.5),
            (get_state, 1),
            (set_state, 1),
            (free_state, 0.5),
            (round_trip, 1.5),
            # (never switches logStatusError off: every Error must stay visible in the log)
            (lambda: api.setDebugLogging(rng.random() < 0.5, rng.choice(_CATEGORIES)), 0.3),
        ]
        if v3:
            actions += [
                (lambda: api.enterEventMode(), 1),
                (lambda: api.enterStepMode(), 1),
                (lambda: api.updateDiscreteStates(), 1),
            ]
            if clocks:
                actions += [
                    (lambda: api.setClock(clocks, [rng.random() < 0.8]), 1.5),
                    (lambda: api.getClock(clocks), 0.5),
                ]
        funcs = [a for a, _ in actions]
        weights = [w for _, w in actions]
        # most sequences start the normal way, then go random
        if rng.random() < 0.8:
            try:
                f.initialize()
            except FMICallException:
                pass
        for _ in range(spec["n_calls"]):
            fn = rng.choices(funcs, weights)[0]
            n0 = len(f.log)
            rec["calls"] += 1
            try:
                fn()
            except FMICallException:
                rec["errors"] += 1
                if len(f.log) == n0:
                    rec["silent_errors"] += 1
            except (ValueError, OverflowError, TypeError) as exc:  # argument conversion in fmpy
                rec["other"].append(repr(exc)[:100])
        for s in states:
            try:
                api.freeFMUState(s)
            except FMICallException:
                pass
        f.free()
        rec["other"] = [o for o in rec["other"] if "OverflowError" not in o][:3]
        return rec


SERIES = {"state": StateSeries, "calls": CallSeries}


def main(argv: list[str]) -> int:
    mode, spec_path = argv[1], Path(argv[2])
    spec = json.loads(spec_path.read_text())
    if mode == "scenario":
        result = SCENARIOS[spec["name"]](**spec["kwargs"])
        print("RESULT " + json.dumps(result), flush=True)
        return 0
    start = int(argv[3])
    series = SERIES[spec["kind"]](spec)
    n = len(series.cases)
    print(f"N {n}", flush=True)
    for i in range(start, n):
        print(f"B {i}", flush=True)
        rec = series.run(i)
        print(f"R {i} {json.dumps(rec)}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
