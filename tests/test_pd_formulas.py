"""C(z) has one definition (robotfmu.design.discretize.PD_FORMULAS): the design toolkit evaluates
it in Python and the builder writes it into the controller FMU's C code (pd_formulas.h). The
compiled C must give the toolkit's coefficients bit for bit.

Consistency checks: both sides come from PD_FORMULAS, so a wrong formula in the table passes
here; the table-free reference of C(z), one per method, is
tests/test_design.py::test_c_of_z_without_the_table."""

import ctypes
import math
import shutil
import subprocess

import numpy as np
import pytest

from robotfmu.builder.compile import fmu_src_dir
from robotfmu.design import METHODS, pd_coefficients
from robotfmu.design.discretize import _checked, pd_formulas_c


class PdCoefficients(ctypes.Structure):
    _fields_ = [("b0", ctypes.c_double), ("b1", ctypes.c_double), ("a1", ctypes.c_double)]


@pytest.fixture(scope="module")
def c_compensator(tmp_path_factory):
    if shutil.which("gcc") is None:
        pytest.skip("gcc not installed")
    d = tmp_path_factory.mktemp("pd")
    (d / "pd_formulas.h").write_text(pd_formulas_c())
    src = fmu_src_dir() / "controller"
    for name in ("compensator.c", "compensator.h"):
        shutil.copy(src / name, d / name)
    so = d / "libpd.so"
    subprocess.run(
        ["gcc", "-std=c99", "-O2", "-fPIC", "-shared", "-Wall", "-Wextra", "-Werror",
         str(d / "compensator.c"), "-o", str(so), "-lm"],
        check=True, capture_output=True,
    )  # fmt: skip
    lib = ctypes.CDLL(str(so))
    lib.pd_coefficients.restype = ctypes.c_int
    lib.pd_coefficients.argtypes = [ctypes.c_double] * 3 + [
        ctypes.c_int, ctypes.c_double, ctypes.POINTER(PdCoefficients)
    ]  # fmt: skip
    return lib


@pytest.mark.parametrize("method", METHODS)
def test_c_equals_toolkit_bit_for_bit(c_compensator, method):
    rng = np.random.default_rng(7)
    for _ in range(300):
        kp, kd = rng.uniform(1.0, 5000.0), rng.uniform(0.5, 200.0)
        ts = rng.uniform(1e-4, 0.05)
        w = rng.uniform(1.0, 0.9 * math.pi / ts)
        c = PdCoefficients()
        rc = c_compensator.pd_coefficients(kp, kd, ts, METHODS.index(method), w, ctypes.byref(c))
        assert rc == 0
        py = pd_coefficients(kp, kd, ts, method, prewarp_omega=w)
        assert (c.b0, c.b1, c.a1) == py, (method, kp, kd, ts, w)


def test_paper_tustin_from_the_c_code(c_compensator):
    c = PdCoefficients()
    c_compensator.pd_coefficients(1000.0, math.sqrt(2000.0), 0.01, 0, 0.0, ctypes.byref(c))
    assert (round(c.b0, 2), round(c.b1, 2), c.a1) == (9944.27, -7944.27, 1.0)  # eq. (26)


def test_c_refuses_what_the_method_does_not_admit(c_compensator):
    c = PdCoefficients()
    assert c_compensator.pd_coefficients(1000.0, 44.7, 0.01, 1, 400.0, ctypes.byref(c)) != 0
    assert c_compensator.pd_coefficients(1000.0, 0.0, 0.01, 3, 0.0, ctypes.byref(c)) != 0
    assert c_compensator.pd_coefficients(1000.0, 44.7, 0.01, 4, 0.0, ctypes.byref(c)) != 0


def test_generated_enum_follows_methods():
    text = pd_formulas_c()
    for i, m in enumerate(METHODS):
        assert f"PD_{m.upper()} = {i}," in text
    assert f"#define PD_N_METHODS {len(METHODS)}" in text


@pytest.mark.parametrize(
    ("expr", "message"),
    [("kp ** 2", "not allowed"), ("sqrt(kp)", "not allowed"), ("kp + x", "not allowed"),
     ("kp + 2", "not allowed")],
)  # fmt: skip
def test_formulas_only_use_what_reads_the_same_in_c(expr, message):
    with pytest.raises(ValueError, match=message):
        _checked(expr, {"kp", "kd", "ts", "w"})
