"""Reference dynamics (robotfmu.dynamics): closed forms, physics identities, conventions, errors."""

import numpy as np
import pytest
from _reference_dynamics import column_mass_matrix, dh_frames, dh_rne, dh_table

from robotfmu import dynamics as dy
from robotfmu import load_robot
from robotfmu.description import RobotDescription, from_dict
from robotfmu.importers import dh


@pytest.fixture(scope="module")
def planar2() -> RobotDescription:
    return load_robot("planar2")


@pytest.fixture(scope="module", params=["puma560", "puma560_akb"])
def puma(request) -> RobotDescription:
    return load_robot(request.param)


def random_poses(robot: RobotDescription, count: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    lo, hi = robot.sampling_limits()
    return rng.uniform(lo, hi, size=(count, robot.n))


DH_RANDOM: dict = {}


def _blocks(n: int) -> dict:
    """[drive], [electrical], [limits], [poses] of a test robot with n joints."""
    return {
        "drive": {
            "source": "test",
            "gear_ratio": [50.0] * n,
            "motor_inertia": [1e-4] * n,
            "viscous_friction": [1e-3] * n,
            "coulomb_friction_pos": [0.0] * n,
            "coulomb_friction_neg": [0.0] * n,
        },
        "electrical": {
            "source": "test",
            "torque_constant": [0.1] * n,
            "back_emf_constant": [0.1] * n,
            "resistance": [1.0] * n,
            "voltage_limit": [24.0] * n,
        },
        "limits": {"source": "test", "q_min_deg": [-180.0] * n, "q_max_deg": [180.0] * n},
        "poses": {"source": "test"},
    }


def dh_robot(convention, *, d, a, alpha, offset, mass, com, inertia, gravity) -> RobotDescription:
    """A DH description built through from_dict (the file layout), COM/inertia in DH frames."""
    DH_RANDOM.update(com=np.asarray(com).tolist(), inertia=np.asarray(inertia).tolist())
    n = len(d)
    return from_dict(
        {
            "name": "dh_test",
            "gravity": list(gravity),
            "kinematics": {
                "source": "test",
                "convention": convention,
                "d": list(d),
                "a": list(a),
                "alpha_deg": np.rad2deg(alpha).tolist(),
                "offset_deg": np.rad2deg(offset).tolist(),
            },
            "links": {
                "source": "test",
                "mass": list(mass),
                "com": DH_RANDOM["com"],
                "inertia": DH_RANDOM["inertia"],
            },
            **_blocks(n),
        }
    )


def random_general_robot(rng, n: int) -> RobotDescription:
    """A general-form chain: random placements (xyz, rpy), random unit axes, random inertias."""
    inertia = []
    for _ in range(n):
        M = rng.normal(size=(3, 3))
        S = M @ M.T * 0.05 + 0.005 * np.eye(3)  # a second-moment matrix: J a body's inertia
        J = np.trace(S) * np.eye(3) - S
        inertia.append([J[0, 0], J[1, 1], J[2, 2], J[0, 1], J[1, 2], J[0, 2]])
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    return from_dict(
        {
            "name": "general_test",
            "gravity": [0.5, -1.0, -9.7],
            "kinematics": {
                "source": "test",
                "convention": "general",
                "xyz": rng.uniform(-0.4, 0.4, (n, 3)).tolist(),
                "rpy": rng.uniform(-np.pi, np.pi, (n, 3)).tolist(),
                "axis": axes.tolist(),
            },
            "links": {
                "source": "test",
                "mass": rng.uniform(0.2, 4.0, n).tolist(),
                "com": rng.uniform(-0.2, 0.2, (n, 3)).tolist(),
                "inertia": inertia,
            },
            **_blocks(n),
        }
    )


# -- planar2 against the textbook closed form -----------------------------------------------------
def planar2_closed_form(robot, q, qd):
    """Two-link planar arm, point masses m1, m2 at the link tips plus Izz about each COM,
    joints about z, gravity g along -y (Spong & Vidyasagar sec. 6.4 with l_c = l)."""
    l1, l2 = robot.dh.a
    m1, m2 = robot.mass
    iz1, iz2 = robot.inertia[:, 2]
    g = -robot.gravity[1]
    c1, c2, c12 = np.cos(q[0]), np.cos(q[1]), np.cos(q[0] + q[1])
    s2 = np.sin(q[1])
    A = np.array(
        [
            [
                m1 * l1**2 + m2 * (l1**2 + l2**2 + 2 * l1 * l2 * c2) + iz1 + iz2,
                m2 * (l2**2 + l1 * l2 * c2) + iz2,
            ],
            [m2 * (l2**2 + l1 * l2 * c2) + iz2, m2 * l2**2 + iz2],
        ]
    )
    D = A + np.diag(robot.gear_ratio**2 * robot.motor_inertia)
    hh = m2 * l1 * l2 * s2
    C = np.array([[-hh * qd[1], -hh * (qd[0] + qd[1])], [hh * qd[0], 0.0]])
    cor = np.array([-hh * (2 * qd[0] * qd[1] + qd[1] ** 2), hh * qd[0] ** 2])
    grav = np.array([g * ((m1 + m2) * l1 * c1 + m2 * l2 * c12), g * m2 * l2 * c12])
    damping = robot.gear_ratio**2 * (
        robot.viscous_friction + robot.torque_constant * robot.back_emf_constant / robot.resistance
    )
    return A, D, C, cor, grav, damping


def test_planar2_closed_form(planar2):
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, 2)
        qd = rng.uniform(-3, 3, 2)
        qdd = rng.uniform(-5, 5, 2)
        A, D, C, cor, grav, damping = planar2_closed_form(planar2, q, qd)
        np.testing.assert_allclose(dy.inertia_matrix(planar2, q), A, rtol=0, atol=1e-12)
        np.testing.assert_allclose(dy.mass_matrix(planar2, q), D, rtol=0, atol=1e-12)
        np.testing.assert_allclose(dy.coriolis_matrix(planar2, q, qd), C, rtol=0, atol=1e-12)
        np.testing.assert_allclose(dy.coriolis(planar2, q, qd), cor, rtol=0, atol=1e-12)
        np.testing.assert_allclose(dy.gravity_torque(planar2, q), grav, rtol=0, atol=1e-12)
        np.testing.assert_allclose(
            dy.rne(planar2, q, qd, qdd), A @ qdd + cor + grav, rtol=0, atol=1e-12
        )
        np.testing.assert_allclose(
            dy.bias(planar2, q, qd), cor + grav + damping * qd, rtol=0, atol=1e-12
        )
        # energies: point masses at the tips, PE = g * (height of each mass)
        ke = 0.5 * qd @ D @ qd
        assert dy.kinetic_energy(planar2, q, qd) == pytest.approx(ke, rel=1e-13)
        l1, l2 = planar2.dh.a
        y1 = l1 * np.sin(q[0])
        y2 = y1 + l2 * np.sin(q[0] + q[1])
        pe = 9.81 * (planar2.mass[0] * y1 + planar2.mass[1] * y2)
        assert dy.potential_energy(planar2, q) == pytest.approx(pe, rel=1e-13, abs=1e-13)


def test_planar2_fkine(planar2):
    q = np.array([0.3, -1.1])
    T = dy.fkine(planar2, q)
    np.testing.assert_allclose(
        T[:2, 3],
        [np.cos(0.3) + 0.8 * np.cos(-0.8), np.sin(0.3) + 0.8 * np.sin(-0.8)],
        atol=1e-15,
    )
    assert T[2, 3] == 0.0
    np.testing.assert_allclose(
        T[:2, :2], [[np.cos(-0.8), -np.sin(-0.8)], [np.sin(-0.8), np.cos(-0.8)]]
    )


# -- PUMA 560: the consensus model in an independent library ------------------------------------
def _pinocchio_from_toml(name: str):
    """Pinocchio's model of a standard-DH description built straight from its TOML (tomllib,
    not robotfmu's loader or joint model): joint j rotates about z of DH frame j-1; DH frame j
    is that frame moved by Tz(d_j) Tx(a_j) Rx(alpha_j), where link j's centre of mass and
    inertia are given; armature G^2 Jm. Returns (model, the TOML's named poses [rad])."""
    import tomllib

    pin = pytest.importorskip("pinocchio")
    from importlib import resources

    raw = tomllib.loads((resources.files("robotfmu") / "robots" / f"{name}.toml").read_text())
    kin, links, drive = raw["kinematics"], raw["links"], raw["drive"]
    assert kin["convention"] == "standard" and not any(kin["offset_deg"])

    def dh_fixed(j):  # Tz(d) Tx(a) Rx(alpha) of row j
        al = np.deg2rad(kin["alpha_deg"][j])
        rot = np.array([[1, 0, 0], [0, np.cos(al), -np.sin(al)], [0, np.sin(al), np.cos(al)]])
        return pin.SE3(rot, np.array([kin["a"][j], 0.0, kin["d"][j]]))

    model = pin.Model()
    model.gravity.linear = np.array(raw["gravity"], dtype=float)
    parent, placement = 0, pin.SE3.Identity()
    for j in range(len(kin["d"])):
        jid = model.addJoint(parent, pin.JointModelRZ(), placement, f"j{j + 1}")
        ixx, iyy, izz, ixy, iyz, ixz = links["inertia"][j]
        inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]], dtype=float)
        body = pin.Inertia(links["mass"][j], np.array(links["com"][j], dtype=float), inertia)
        model.appendBodyToJoint(jid, body, dh_fixed(j))
        parent, placement = jid, dh_fixed(j)
    model.armature = np.array(drive["gear_ratio"]) ** 2 * np.array(drive["motor_inertia"])
    poses = {k: np.deg2rad(v) for k, v in raw["poses"].items() if k != "source"}
    return model, poses


def test_puma560_against_pinocchio_from_the_dh_table():
    """The consensus PUMA 560 (mass matrix with G^2 Jm, gravity torques) equals Pinocchio's CRBA
    and generalized gravity on a model built from the TOML's DH rows, at the named poses and 50
    random ones. (The values this test used to pin were typed from the Robotics Toolbox's
    printout; these are computed here.)"""
    model, poses = _pinocchio_from_toml("puma560")
    import pinocchio as pin

    data = model.createData()
    r = load_robot("puma560")
    states = [poses[k] for k in ("qz", "qr", "qs", "qn")] + list(random_poses(r, 50, seed=14))
    for q in states:
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        np.testing.assert_allclose(dy.mass_matrix(r, q), M, rtol=0, atol=1e-12)
        g = pin.computeGeneralizedGravity(model, data, q)
        np.testing.assert_allclose(dy.gravity_torque(r, q), g, rtol=0, atol=1e-11)
    # not vacuous: the shoulder carries the arm, the joints couple
    g_qz = pin.computeGeneralizedGravity(model, data, poses["qz"])
    assert g_qz[1] > 30.0 and np.abs(pin.crba(model, data, poses["qn"])[0, 1]) > 0.1


# -- PUMA 560, both descriptions ------------------------------------------------------------------
def test_mass_matrix_spd_1000_poses(puma):
    q = random_poses(puma, 1000, seed=2)
    D = dy.mass_matrix(puma, q)
    assert D.shape == (1000, 6, 6)
    np.testing.assert_allclose(D, np.swapaxes(D, -1, -2), rtol=0, atol=1e-14)
    eig = np.linalg.eigvalsh(D)
    # A(q) is positive semi-definite, so D = A + diag(G^2 Jm) >= min(G^2 Jm) > 0
    assert eig.min() >= puma.reflected_motor_inertia.min() * (1 - 1e-12)
    assert np.linalg.eigvalsh(dy.inertia_matrix(puma, q)).min() > -1e-12
    # batched and single evaluation agree
    np.testing.assert_allclose(D[17], dy.mass_matrix(puma, q[17]), rtol=0, atol=1e-15)


def test_coriolis_matrix_times_qd_is_rne_coriolis(puma):
    rng = np.random.default_rng(3)
    q = random_poses(puma, 20, seed=3)
    qd = rng.uniform(-2, 2, q.shape)
    C = dy.coriolis_matrix(puma, q, qd)
    np.testing.assert_allclose(
        np.einsum("...ij,...j->...i", C, qd), dy.coriolis(puma, q, qd), rtol=0, atol=1e-12
    )


def test_Ddot_minus_2C_is_skew(puma):
    """dD/dt by central differences along qd; dD/dt - 2C(q, qd) must be skew-symmetric."""
    rng = np.random.default_rng(40)
    eps = 1e-6
    sizes = []
    for q in random_poses(puma, 5, seed=4):
        qd = rng.uniform(-2, 2, 6)
        Ddot = (dy.mass_matrix(puma, q + eps * qd) - dy.mass_matrix(puma, q - eps * qd)) / (2 * eps)
        N = Ddot - 2 * dy.coriolis_matrix(puma, q, qd)
        np.testing.assert_allclose(N + N.T, 0, atol=1e-8)
        sizes.append((np.abs(Ddot).max(), np.abs(N).max()))
    # not vacuous: dD/dt and dD/dt - 2C are far from zero
    assert max(s[0] for s in sizes) > 0.5 and max(s[1] for s in sizes) > 0.1


def test_complex_step_derivative_matches_finite_difference(puma):
    q = random_poses(puma, 1, seed=5)[0]
    dD = dy.mass_matrix_derivatives(puma, q)
    for i in range(6):
        e = np.zeros(6)
        e[i] = 1e-6
        fd = (dy.mass_matrix(puma, q + e) - dy.mass_matrix(puma, q - e)) / 2e-6
        np.testing.assert_allclose(dD[i], fd, atol=1e-8)


def test_gravity_joint1_vanishes(puma):
    q = random_poses(puma, 1000, seed=6)
    g = dy.gravity_torque(puma, q)
    assert np.abs(g[:, 0]).max() < 1e-12
    assert np.abs(g[:, 1]).max() > 10  # shoulder carries the arm


def test_gravity_torque_is_gradient_of_potential_energy(puma):
    """g(q) = dPE/dq (eq. (2)); PE from the COM heights, independent of Newton-Euler."""
    for q in random_poses(puma, 5, seed=13):
        grad = np.empty(6)
        for i in range(6):
            e = np.zeros(6)
            e[i] = 1e-6
            grad[i] = (dy.potential_energy(puma, q + e) - dy.potential_energy(puma, q - e)) / 2e-6
        np.testing.assert_allclose(dy.gravity_torque(puma, q), grad, atol=1e-7)


def test_kinetic_energy_from_link_velocities_equals_quadratic_form(puma):
    rng = np.random.default_rng(7)
    q = random_poses(puma, 50, seed=7)
    qd = rng.uniform(-2, 2, q.shape)
    ke = dy.kinetic_energy(puma, q, qd)
    quad = 0.5 * np.einsum("...i,...ij,...j->...", qd, dy.mass_matrix(puma, q), qd)
    np.testing.assert_allclose(ke, quad, rtol=1e-13)


def test_work_energy_balance(puma):
    """V = 0, Bm = 0, Kb = 0: no damping, no input: KE + PE is conserved (eq. (13))."""
    r = puma.replace(viscous_friction=0.0, back_emf_constant=0.0)
    q0 = r.pose("qn")
    qd0 = np.array([0.5, -0.4, 0.8, 1.0, -1.2, 2.0])
    t_eval = np.linspace(0, 1.0, 11)
    t, x = dy.simulate(
        r, (0.0, 1.0), np.concatenate([q0, qd0]), np.zeros(6), rtol=1e-12, atol=1e-12, t_eval=t_eval
    )
    q, qd = x[:, :6], x[:, 6:]
    ke = 0.5 * np.einsum("ti,tij,tj->t", qd, dy.mass_matrix(r, q), qd)
    pe = dy.potential_energy(r, q)
    E = ke + pe
    assert np.ptp(pe) > 1.0  # the arm really moves (PE swings by more than 1 J)
    drift = np.abs(E - E[0]).max() / max(np.abs(E[0]), np.ptp(pe))
    assert drift < 1e-8


def test_energy_dissipated_with_damping(puma):
    """With back-EMF and viscous damping on, V = 0: energy decreases by int qd^T b qd dt."""
    q0 = puma.pose("qn")
    qd0 = np.array([0.5, -0.4, 0.8, 1.0, -1.2, 2.0])
    t, x = dy.simulate(
        puma,
        (0.0, 0.05),
        np.concatenate([q0, qd0]),
        np.zeros(6),
        rtol=1e-11,
        atol=1e-11,
        t_eval=np.linspace(0, 0.05, 401),
    )
    q, qd = x[:, :6], x[:, 6:]
    E = dy.kinetic_energy(puma, q, qd) + dy.potential_energy(puma, q)
    power = np.sum(puma.electrical_damping * qd**2, axis=1)
    from scipy.integrate import simpson

    assert E[0] - E[-1] == pytest.approx(simpson(power, x=t), rel=1e-6)


# -- the general joint model: DH descriptions, CRBA ----------------------------------------------
@pytest.mark.parametrize("name", ["puma560", "puma560_akb", "planar2"])
def test_dh_description_in_general_form_equals_dh_path(name):
    """The description (written in DH, converted into placements + axes when loaded) gives the
    torques, frames and mass matrix of the DH chain itself (tests/_reference_dynamics.py builds
    the DH frames from the file's rows and runs its own Newton-Euler on them), to 1e-12."""
    r = load_robot(name)
    assert r.convention in ("standard", "modified") and r.dh is not None
    tab = dh_table(name)
    rng = np.random.default_rng(21)
    worst = 0.0
    for _ in range(100):
        q, qd, qdd = rng.uniform(-np.pi, np.pi, (3, r.n)) * [[1], [0.7], [2]]
        ref = dh_rne(tab, q, qd, qdd)
        worst = max(worst, np.abs(dy.rne(r, q, qd, qdd) - ref).max() / np.abs(ref).max())
        np.testing.assert_allclose(dy.link_transforms(r, q), dh_frames(tab, q), atol=1e-14)
        g_ref = dh_rne(tab, q, 0 * q, 0 * q)
        np.testing.assert_allclose(dy.gravity_torque(r, q), g_ref, atol=1e-12 * np.abs(g_ref).max())
        A_ref = np.column_stack([dh_rne(tab, q, 0 * q, e, gravity=False) for e in np.eye(r.n)])
        np.testing.assert_allclose(dy.inertia_matrix(r, q), A_ref, atol=1e-12 * np.abs(A_ref).max())
    assert worst < 1e-12


@pytest.mark.parametrize("name", ["puma560", "puma560_akb", "planar2"])
def test_crba_equals_column_newton_euler(name):
    """A(q) by the composite-rigid-body algorithm equals the n-column Newton-Euler mass matrix
    (the previous production path, kept in tests/_reference_dynamics.py) to 1e-12, batched."""
    r = load_robot(name)
    q = random_poses(r, 100, seed=22)
    A = dy.inertia_matrix(r, q)
    ref = column_mass_matrix(r, q)
    scale = np.abs(ref).max(axis=(-1, -2), keepdims=True)
    assert np.abs(A - ref).max() > 0 or r.n == 2  # two different algorithms, not a copy
    assert (np.abs(A - ref) / scale).max() < 1e-12
    np.testing.assert_array_equal(A, np.swapaxes(A, -1, -2))  # exactly symmetric by construction


def test_general_chain_crba_and_energy():
    """A random general chain (rotated axes, non-zero rpy, products of inertia, gravity off the
    axes): CRBA == columns, qd^T D qd / 2 == kinetic energy from link velocities, D SPD."""
    r = random_general_robot(np.random.default_rng(23), 7)
    q = random_poses(r, 50, seed=24)
    qd = np.random.default_rng(25).uniform(-2, 2, q.shape)
    A = dy.inertia_matrix(r, q)
    ref = column_mass_matrix(r, q)
    assert np.abs(A - ref).max() < 1e-12 * np.abs(ref).max()
    ke = dy.kinetic_energy(r, q, qd)
    quad = 0.5 * np.einsum("...i,...ij,...j->...", qd, dy.mass_matrix(r, q), qd)
    np.testing.assert_allclose(ke, quad, rtol=1e-12)
    assert np.linalg.eigvalsh(A).min() > 0


def test_standard_to_modified_same_torques():
    std = load_robot("puma560")
    mod = dh.standard_to_modified(std)
    assert mod.convention == "modified" and mod.dh.convention == "modified"
    rng = np.random.default_rng(8)
    q = random_poses(std, 200, seed=8)
    qd = rng.uniform(-2, 2, q.shape)
    qdd = rng.uniform(-5, 5, q.shape)
    t_std = dy.rne(std, q, qd, qdd)
    assert np.abs(t_std).max() > 10
    np.testing.assert_allclose(dy.rne(mod, q, qd, qdd), t_std, rtol=0, atol=1e-10)
    np.testing.assert_allclose(dy.mass_matrix(mod, q), dy.mass_matrix(std, q), rtol=0, atol=1e-10)
    # the modified rows of the rewritten description are the DH path of the same arm
    tab = dh_table("puma560")
    tab_mod = dict(tab, convention="modified", a=mod.dh.a, alpha=mod.dh.alpha)
    tab_mod["com"], tab_mod["inertia"] = mod.com, mod.inertia
    for k in range(5):
        np.testing.assert_allclose(
            dh_rne(tab_mod, q[k], qd[k], qdd[k]), t_std[k], atol=1e-12 * np.abs(t_std[k]).max()
        )
    # kinematics: standard frame n = modified frame n * tool
    tool = dh.standard_to_modified_tool(std)
    np.testing.assert_allclose(dy.fkine(mod, q) @ tool, dy.fkine(std, q), atol=1e-14)


def test_standard_to_modified_general_chain():
    """A random standard-DH chain with offsets, products of inertia and a nonzero last a_n,
    alpha_n: the modified rewrite has the same torques, energies and (with the tool) frames."""
    rng = np.random.default_rng(9)
    n = 6
    inertia = []
    for _ in range(n):
        M = rng.normal(size=(3, 3))
        S = M @ M.T * 0.1 + 0.01 * np.eye(3)  # a second-moment matrix: J a body's inertia
        J = np.trace(S) * np.eye(3) - S
        inertia.append([J[0, 0], J[1, 1], J[2, 2], J[0, 1], J[1, 2], J[0, 2]])
    std = dh_robot(
        "standard",
        d=rng.uniform(-0.3, 0.3, n),
        a=rng.uniform(-0.5, 0.5, n),
        alpha=rng.uniform(-np.pi, np.pi, n),
        offset=rng.uniform(-1, 1, n),
        mass=rng.uniform(0.5, 5, n),
        com=rng.uniform(-0.2, 0.2, (n, 3)),
        inertia=np.array(inertia),
        gravity=[1.0, -2.0, -9.0],
    )
    mod = dh.standard_to_modified(std)
    q = random_poses(std, 50, seed=10)
    qd = rng.uniform(-2, 2, q.shape)
    qdd = rng.uniform(-5, 5, q.shape)
    np.testing.assert_allclose(dy.rne(mod, q, qd, qdd), dy.rne(std, q, qd, qdd), atol=1e-10)
    np.testing.assert_allclose(
        dy.kinetic_energy(mod, q, qd), dy.kinetic_energy(std, q, qd), rtol=1e-12
    )
    np.testing.assert_allclose(dy.potential_energy(mod, q), dy.potential_energy(std, q), atol=1e-12)
    tool = dh.standard_to_modified_tool(std)
    np.testing.assert_allclose(dy.fkine(mod, q) @ tool, dy.fkine(std, q), atol=1e-14)
    # the general form equals the DH path of this chain too
    tab = {
        "convention": "standard",
        **{k: std.dh.__dict__[k] for k in ("d", "a", "alpha", "offset")},
        "mass": std.mass,
        "com": np.asarray(DH_RANDOM["com"]),
        "inertia": np.asarray(DH_RANDOM["inertia"]),
        "gravity": std.gravity,
    }
    for k in range(10):
        ref = dh_rne(tab, q[k], qd[k], qdd[k])
        np.testing.assert_allclose(
            dy.rne(std, q[k], qd[k], qdd[k]), ref, atol=1e-12 * abs(ref).max()
        )
    # a general chain: gravity on joint 1 no longer vanishes, and Ddot - 2C is still skew
    q0, qd0 = q[0], qd[0]
    eps = 1e-6
    Ddot = (dy.mass_matrix(mod, q0 + eps * qd0) - dy.mass_matrix(mod, q0 - eps * qd0)) / (2 * eps)
    N = Ddot - 2 * dy.coriolis_matrix(mod, q0, qd0)
    np.testing.assert_allclose(N + N.T, 0, atol=1e-7)


def test_standard_to_modified_rejects_modified():
    with pytest.raises(ValueError, match="already in modified DH"):
        dh.standard_to_modified(load_robot("puma560_akb"))


# -- motor model, eq. (1), (13)-(15) --------------------------------------------------------------
def test_forward_inverse_dynamics_are_inverse(puma):
    rng = np.random.default_rng(11)
    for q in random_poses(puma, 10, seed=11):
        qd = rng.uniform(-1, 1, 6)
        qdd = rng.uniform(-3, 3, 6)
        V = dy.inverse_dynamics_voltage(puma, q, qd, qdd)
        np.testing.assert_allclose(
            dy.forward_dynamics(puma, q, qd, V, saturate=False), qdd, rtol=0, atol=1e-10
        )
        V2 = rng.uniform(-30, 30, 6)
        qdd2 = dy.forward_dynamics(puma, q, qd, V2)
        np.testing.assert_allclose(dy.inverse_dynamics_voltage(puma, q, qd, qdd2), V2, atol=1e-10)
        # with Coulomb friction on
        qdd3 = dy.forward_dynamics(puma, q, qd, V2, coulomb=True)
        np.testing.assert_allclose(
            dy.inverse_dynamics_voltage(puma, q, qd, qdd3, coulomb=True), V2, atol=1e-10
        )


def test_motor_equation_1_and_load_torque(puma):
    """Along the motor-augmented model, eq. (1) holds per joint with r = 1/G and theta_m = G q,
    and the load torque is the rigid-arm torque of eq. (2)."""
    rng = np.random.default_rng(12)
    for coulomb in (False, True):
        for q in random_poses(puma, 5, seed=12):
            qd = rng.uniform(-1, 1, 6)
            V = rng.uniform(-30, 30, 6)
            qdd = dy.forward_dynamics(puma, q, qd, V, coulomb=coulomb)
            tau_l = dy.load_torque(puma, qd, qdd, V, coulomb=coulomb)
            np.testing.assert_allclose(tau_l, dy.rne(puma, q, qd, qdd), atol=1e-10)
            G, Jm, Bm = puma.gear_ratio, puma.motor_inertia, puma.viscous_friction
            Km, Kb, R = puma.torque_constant, puma.back_emf_constant, puma.resistance
            lhs = Jm * G * qdd + (Bm + Km * Kb / R) * G * qd
            rhs = Km / R * V - tau_l / G
            if coulomb:
                lhs = lhs + dy.coulomb_torque(puma, qd) / G
            np.testing.assert_allclose(lhs, rhs, rtol=1e-10, atol=1e-12)
            i = dy.motor_current(puma, qd, V)
            np.testing.assert_allclose(i, (V - Kb * G * qd) / R, rtol=1e-14)
            np.testing.assert_allclose(dy.input_torque(puma, V), G * Km / R * V, rtol=1e-14)


def test_coulomb_torque_signs():
    r = load_robot("puma560")
    qd = np.array([1.0, 1.0, -1.0, 0.0, -2.0, 3.0])
    tc = dy.coulomb_torque(r, qd)
    G = r.gear_ratio
    # motor velocity G qd: joint1 G<0, qd>0 -> negative -> Tc-; joint 4 at rest -> 0
    expect = G * np.array(
        [
            r.coulomb_friction_neg[0],
            r.coulomb_friction_pos[1],
            r.coulomb_friction_pos[2],
            0.0,
            r.coulomb_friction_neg[4],
            r.coulomb_friction_pos[5],
        ]
    )
    np.testing.assert_allclose(tc, expect, rtol=1e-15)
    assert np.all(tc * qd >= 0)  # dissipative: friction in h opposes the motion
    q = r.pose("qn")
    np.testing.assert_allclose(dy.bias(r, q, qd, coulomb=True) - dy.bias(r, q, qd), tc, atol=1e-12)


def test_voltage_saturation():
    r = load_robot("puma560")
    V = np.array([100.0, -100.0, 10.0, 0.0, 39.0, -41.0])
    np.testing.assert_allclose(
        dy.input_torque(r, V), r.input_gain * np.array([40, -40, 10, 0, 39, -40]), rtol=1e-15
    )
    np.testing.assert_allclose(dy.input_torque(r, V, saturate=False), r.input_gain * V)


def test_simulate_zoh_matches_piecewise_simulate():
    r = load_robot("planar2")
    x0 = np.array([0.2, -0.3, 0.0, 0.1])
    tp = np.array([0.0, 0.01, 0.02, 0.03])
    Vs = np.array([[1.0, -2.0], [3.0, 0.5], [-1.0, 1.0]])
    t, x = dy.simulate_zoh(r, tp, x0, Vs)
    assert x.shape == (4, 4)
    xk = x0
    for k in range(3):
        _, xs = dy.simulate(r, (tp[k], tp[k + 1]), xk, Vs[k])
        xk = xs[-1]
        np.testing.assert_allclose(x[k + 1], xk, rtol=1e-14, atol=1e-14)
    # first step against a short Taylor check: x(t) ~ x0 + f(x0) t for tiny t
    f = dy.rhs(0.0, x0, r, Vs[0])
    _, xs = dy.simulate(r, (0.0, 1e-6), x0, Vs[0], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(xs[-1], x0 + f * 1e-6, atol=1e-10)


# -- bad input ------------------------------------------------------------------------------------
def test_bad_input_messages(planar2):
    r = load_robot("puma560")
    q, qd = np.zeros(6), np.zeros(6)
    with pytest.raises(ValueError, match=r"q has shape \(5,\).*6 joints"):
        dy.mass_matrix(r, np.zeros(5))
    with pytest.raises(ValueError, match=r"qd\[2\] = nan: not finite"):
        dy.rne(r, q, [0, 0, np.nan, 0, 0, 0], q)
    with pytest.raises(ValueError, match=r"q\[0\] = inf"):
        dy.gravity_torque(r, [np.inf, 0, 0, 0, 0, 0])
    with pytest.raises(ValueError, match=r"V\[1\] = nan"):
        dy.forward_dynamics(r, q, qd, [0, np.nan, 0, 0, 0, 0])
    with pytest.raises(ValueError, match=r"qdd has shape \(7,\)"):
        dy.inverse_dynamics_voltage(r, q, qd, np.zeros(7))
    with pytest.raises(ValueError, match=r"x0 = .*not finite"):
        dy.simulate(planar2, (0, 1), [0, np.nan, 0, 0], np.zeros(2))
    with pytest.raises(ValueError, match=r"x0 has shape \(3,\)"):
        dy.simulate(planar2, (0, 1), [0, 0, 0], np.zeros(2))
    with pytest.raises(ValueError, match=r"x = .*not finite"):
        dy.rhs(0.0, [np.nan, 0, 0, 0], planar2, np.zeros(2))
    with pytest.raises(ValueError, match="gravity"):
        dy.rne(r, q, q, q, gravity=[0, 0])
    with pytest.raises(TypeError, match="RobotDescription"):
        dy.mass_matrix("puma560", q)
    with pytest.raises(ValueError, match=r"V_steps has shape"):
        dy.simulate_zoh(planar2, [0, 0.1, 0.2], np.zeros(4), np.zeros((3, 2)))
