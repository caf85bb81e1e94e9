"""The block on the manipulator (RD-8, thesis Ch. 2.5): Eq 2.3 against an independent
Lagrange-multiplier derivation from Eq 2.1, the modes' free dimensions, guards at the domain's
end, plastic impacts (energy), the transition map and named errors."""

import math

import numpy as np
import pytest
from pydrake.symbolic import Jacobian, Variable, cos, sin
from scipy.optimize import nnls

from rolling_drake.dynamics.planar_arm import (
    body_twist_from_table_velocity,
    table_acceleration_from_body,
)
from rolling_drake.errors import OptionsError, RollingDrakeError
from rolling_drake.hybrid.block import (
    FIG_2_3,
    BlockError,
    BlockModel,
    ContactMode,
    parse_mode,
    plate_modes,
    station_hand_input,
)
from rolling_drake.hybrid.block_params import BlockParams, BlockTaskParams, LedgeParams

MODEL = BlockModel()
P = MODEL.params
W, H = P.block.width / 2, P.block.height / 2
HOME = P.home_hand_pose()


def _eq21_lagrange(theta_l):
    """Eq 2.1 (h_m = 0) for a corner whose centre line is at theta_o + theta_l, differentiated
    symbolically: returns f(q, qd, u) -> (q_o'', lambda) from M q_o'' = F_g + A_o^T lambda and
    A q'' + Adot q' = 0 (lambda: the force on the block, in T)."""
    q = [Variable(n) for n in ("xm", "ym", "tm", "xo", "yo", "to")]
    qd = [Variable(n + "d") for n in ("xm", "ym", "tm", "xo", "yo", "to")]
    wc = Variable("wc")
    ell = math.hypot(W, H)
    xm, ym, tm, xo, yo, to = q
    phi = np.array([
        xo - ell * cos(to + theta_l) - (xm + wc * cos(tm)),
        yo - ell * sin(to + theta_l) - (ym + wc * sin(tm)),
    ])  # fmt: skip
    A = Jacobian(phi, q)
    Aqd = [sum(A[i, k] * qd[k] for k in range(6)) for i in range(2)]
    Jq = Jacobian(Aqd, q)
    Adot_qd = [sum(Jq[i, k] * qd[k] for k in range(6)) for i in range(2)]
    m, j, g = MODEL.mass, MODEL.inertia, MODEL.g

    def solve(qv, qdv, u, wcv):
        env = {**dict(zip(q, qv, strict=True)), **dict(zip(qd, qdv, strict=True)), wc: wcv}
        An = np.array([[e.Evaluate(env) for e in row] for row in A])
        bn = np.array([e.Evaluate(env) for e in Adot_qd])
        A_m, A_o = An[:, :3], An[:, 3:]
        K = np.block([[np.diag([m, m, j]), -A_o.T], [A_o, np.zeros((2, 2))]])
        rhs = np.concatenate([[0.0, -m * g, 0.0], -(A_m @ u) - bn])
        sol = np.linalg.solve(K, rhs)
        return sol[:3], sol[3:]

    def hand_velocity(qv, qdo, tmd, wcv):
        # A q' = 0 with x_m', y_m' unknown: A_m[:, :2] = -I.
        env = {
            **dict(zip(q, qv, strict=True)),
            **dict(zip(qd, [0, 0, tmd, *qdo], strict=True)),
            wc: wcv,
        }
        An = np.array([[e.Evaluate(env) for e in row] for row in A])
        return An @ np.array([0.0, 0.0, tmd, *qdo])

    return solve, hand_velocity, ell


@pytest.mark.parametrize("corner, theta_l", [(0, math.atan2(H, W)), (1, math.atan2(H, -W))])
def test_eq_2_3_matches_lagrange_multipliers_from_eq_2_1(corner, theta_l):
    solve, hand_velocity, ell = _eq21_lagrange(theta_l)
    rng = np.random.default_rng(corner)
    th_mu = math.atan(P.block.mu)
    for _ in range(20):
        tm, to = rng.uniform(-0.6, 0.6), rng.uniform(-1.0, 1.0)
        wc = rng.uniform(-0.15, 0.15)
        xo, yo = rng.uniform(0.4, 0.7), rng.uniform(0.4, 0.6)
        psi = to + theta_l
        xm = xo - ell * math.cos(psi) - wc * math.cos(tm)
        ym = yo - ell * math.sin(psi) - wc * math.sin(tm)
        qdo, tmd = rng.normal(size=3), rng.normal()
        vm = hand_velocity([xm, ym, tm, xo, yo, to], qdo, tmd, wc)
        x = np.array([xm, ym, tm, xo, yo, to, vm[0], vm[1], tmd, *qdo])
        f_l, f_r, tmdd = rng.uniform(0.0, 1.0), rng.uniform(0.0, 1.0), rng.normal()
        # Eq 2.3 and the hand input realizing (f_l, f_r, theta_m'').
        assert MODEL.centerline_angle(corner, to) == pytest.approx(psi)
        qdd_eq23 = MODEL.rolling_object_acceleration(tm, psi, f_l, f_r)
        u = MODEL.hand_acceleration_from_rolling(corner, x, f_l, f_r, tmdd)
        assert u[2] == tmdd
        qdd_lm, lam = solve(x[:6], x[6:], u, wc)
        np.testing.assert_allclose(qdd_eq23, qdd_lm, rtol=1e-9, atol=1e-9)
        # The multiplier is the contact force: f_l and f_r on the cone's edges.
        e_l = np.array([-math.sin(tm + th_mu), math.cos(tm + th_mu)])
        e_r = np.array([-math.sin(tm - th_mu), math.cos(tm - th_mu)])
        np.testing.assert_allclose(lam, f_l * e_l + f_r * e_r, rtol=1e-9, atol=1e-12)
        # g_l, g_r: the library's KKT recovers the cone forces and the same accelerations.
        np.testing.assert_allclose(MODEL.rolling_cone_forces(corner, x, u), [f_l, f_r], atol=1e-10)
        np.testing.assert_allclose(MODEL.derivative(f"plate.corner{corner}.F", x, u)[9:], qdd_lm,
                                   atol=1e-9)  # fmt: skip


def test_pfaffian_rows_of_a_fixed_corner_are_eq_2_2():
    rng = np.random.default_rng(9)
    for _ in range(10):
        x = MODEL.place("FN", (0.5, 0.45, rng.uniform(-0.5, 0.5)), rng.normal(size=3),
                        s=rng.uniform(-0.1, 0.1), tilt=rng.uniform(0.1, 1.4))  # fmt: skip
        tm, w_c = x[2], MODEL.corner_terms("plate", 0, x)[0][0]
        psi = MODEL.centerline_angle(0, x[5])
        ell = math.hypot(W, H)
        A2 = np.array([
            [1, 0, -w_c * math.sin(tm), -1, 0, -ell * math.sin(psi)],
            [0, 1, w_c * math.cos(tm), 0, -1, ell * math.cos(psi)],
        ])  # fmt: skip
        R = np.array([[math.cos(tm), -math.sin(tm)], [math.sin(tm), math.cos(tm)]])
        np.testing.assert_allclose(-R @ MODEL.pfaffian("FN", x), A2, atol=1e-12)
        np.testing.assert_allclose(MODEL.pfaffian("FN", x) @ x[6:12], 0.0, atol=1e-12)


def test_fig_2_3_free_dimensions():
    expected = {"NN": 15, "FF": 9, "FN": 11, "NF": 11, "LN": 13, "NL": 13, "RN": 13, "NR": 13,
                "LL": 11, "RR": 11}  # fmt: skip
    assert {n: parse_mode(n).free_dimensions for n in FIG_2_3} == expected


def _numeric_rank(mode, x):
    # Rank of d rho / d q of the mode's rows by central differences (independent of A_o, A_m).
    J = []
    for corner, axis in mode.rows:
        j = 0 if axis == "t" else 1
        row = []
        for i in range(6):
            xp, xm = x.copy(), x.copy()
            xp[i] += 1e-6
            xm[i] -= 1e-6
            rp = MODEL.corner_terms(mode.surface, corner, xp)[0][j]
            rm = MODEL.corner_terms(mode.surface, corner, xm)[0][j]
            row.append((rp - rm) / 2e-6)
        J.append(row)
    return np.linalg.matrix_rank(np.array(J), tol=1e-6) if J else 0


def test_the_25_plate_modes_and_their_dimensions_by_rank():
    modes = plate_modes()
    assert len(modes) == 25 and len({m.name for m in modes}) == 25
    counts = {}
    for mode in modes:
        key = (mode.feature, mode.state if mode.surface else "-")
        counts[key] = counts.get(key, 0) + 1
        x = MODEL.place(mode, (0.5, 0.45, 0.2), (0.1, -0.2, 0.3), s=0.02, s_dot=0.1, tilt=0.4,
                        tilt_rate=0.7)  # fmt: skip
        np.testing.assert_allclose(MODEL.constraint_residual(mode, x), 0.0, atol=1e-12)
        assert mode.free_dimensions == 15 - 2 * _numeric_rank(mode, x)
        expected = {None: 15, ("corner", "F"): 11, ("face", "F"): 9}.get(
            None if mode.surface is None else (mode.feature, mode.state),
            13 if mode.feature == "corner" else 11,
        )
        assert mode.free_dimensions == expected
    assert counts == {("corner", s): 4 for s in "FLR"} | {("face", s): 4 for s in "FLR"} | {
        (None, "-"): 1
    }


def _in_face_cone(x, u, k=0):
    """Independent domain of a fixed face: the wrench needed to move the block with the plate
    is a non-negative combination of the 4 cone edges at its two corners (NNLS residual 0)."""
    mode = ContactMode("plate", "face", k, "F")
    qdd = MODEL.solve(mode, x, u).qdd_o
    wrench = MODEL.M @ qdd - np.array([0.0, -MODEL.mass * MODEL.g, 0.0])
    th_mu, tm = math.atan(P.block.mu), x[2]
    cols = []
    for c in mode.corners:
        c_, s_ = math.cos(x[5]), math.sin(x[5])
        d = np.array([[c_, -s_], [s_, c_]]) @ MODEL.corner_offsets[c]  # centre -> corner
        for s in (1, -1):
            e = np.array([-math.sin(tm + s * th_mu), math.cos(tm + s * th_mu)])
            cols.append([e[0], e[1], d[0] * e[1] - d[1] * e[0]])
    _, res = nnls(np.array(cols).T, wrench)
    return res <= 1e-9 * max(1.0, np.linalg.norm(wrench))


def _bisect(f, a, b, n=60):
    fa = f(a)
    for _ in range(n):
        mid = 0.5 * (a + b)
        if f(mid) == fa:
            a = mid
        else:
            b = mid
    return 0.5 * (a + b)


def test_mode_estimator_recovers_every_mode_from_noisy_poses():
    rng = np.random.default_rng(11)
    modes = list(plate_modes()) + [ContactMode("ledge", "face", 2, "F"),
                                          ContactMode("ledge", "corner", 3, "L")]  # fmt: skip
    for mode in modes:
        for _ in range(5):
            hand = (0.55, 0.5, rng.uniform(-0.3, 0.3))
            surface_s = 0.05 if mode.surface == "ledge" else rng.uniform(-0.1, 0.05)
            x = MODEL.place(mode, hand, rng.normal(size=3) * 0.2, s=surface_s,
                            s_dot={"L": -0.2, "R": 0.2}.get(mode.state, 0.0),
                            tilt=rng.uniform(0.3, 1.2), tilt_rate=rng.normal())  # fmt: skip
            if mode.surface is None:
                x[4] += 0.05  # in flight, 5 cm above the plate
            # The camera's noise (0.2 mm, 0.003 rad; velocities to 5 mm/s).
            x[3:5] += rng.normal(size=2) * 2e-4
            x[5] += rng.normal() * 3e-3
            x[9:12] += rng.normal(size=3) * np.array([5e-3, 5e-3, 0.05])
            assert MODEL.estimate_mode(x) == mode.name


def test_fixed_face_guards_fire_where_the_wrench_leaves_the_cone():
    rng = np.random.default_rng(3)
    mode = parse_mode("FF")
    for _ in range(12):
        x = MODEL.place(mode, (0.55, 0.5, rng.uniform(-0.3, 0.3)), rng.normal(size=3) * 0.3,
                        s=-W)  # fmt: skip
        u0 = np.zeros(3)
        assert _in_face_cone(x, u0) == (min(MODEL.force_witnesses(mode, MODEL.solve(mode, x, u0))
                                            .values()) > 0)  # fmt: skip
        if not _in_face_cone(x, u0):
            continue
        du = rng.normal(size=3) * np.array([5.0, 5.0, 200.0])
        t_dom = _bisect(lambda t, x=x, u0=u0, du=du: _in_face_cone(x, u0 + t * du), 0.0, 10.0)
        t_wit = _bisect(
            lambda t, x=x, u0=u0, du=du: (
                min(MODEL.force_witnesses(mode, MODEL.solve(mode, x, u0 + t * du)).values()) > 0
            ),
            0.0,
            10.0,
        )
        assert t_wit == pytest.approx(t_dom, rel=1e-6, abs=1e-9)
        if t_wit > 9.99:
            continue
        # On the guard the named target's forces fit and its accelerations equal FF's
        # (the transition is smooth: sliding or rolling starts from the same motion).
        u = u0 + t_wit * du
        wit = MODEL.force_witnesses(mode, MODEL.solve(mode, x, u))
        name = min(wit, key=wit.get)
        targets = [g.target for g in MODEL.transition_map()[mode.name].guards if g.name == name]
        entered = next(t for t in targets if t == "flight" or MODEL.fits(t, x, u, tol=1e-6))
        assert entered != "flight"
        np.testing.assert_allclose(
            MODEL.solve(entered, x, u).qdd_o, MODEL.solve(mode, x, u).qdd_o, atol=1e-5
        )


def test_rolling_corner_guards_fire_on_the_cone_edges():
    rng = np.random.default_rng(4)
    mode = parse_mode("FN")
    mu = P.block.mu
    fired = set()
    for _ in range(20):
        x = MODEL.place(mode, (0.55, 0.5, rng.uniform(-0.3, 0.3)), rng.normal(size=3) * 0.3,
                        s=rng.uniform(-0.1, 0.1), tilt=rng.uniform(0.2, 1.2),
                        tilt_rate=rng.normal())  # fmt: skip

        def in_cone(u, x=x):
            sol = MODEL.solve(mode, x, u)
            return sol.normal(0) >= 0 and abs(sol.tangential(0)) <= mu * sol.normal(0)

        u0 = MODEL.hand_acceleration_from_rolling(0, x, 0.2, 0.2, 0.0)
        assert in_cone(u0)
        du = rng.normal(size=3) * np.array([3.0, 3.0, 50.0])
        t_dom = _bisect(lambda t, u0=u0, du=du: in_cone(u0 + t * du), 0.0, 20.0)
        if t_dom > 19.9:
            continue
        wit = MODEL.force_witnesses(mode, MODEL.solve(mode, x, u0 + t_dom * du))
        name = min(wit, key=wit.get)
        assert wit[name] == pytest.approx(0.0, abs=1e-8)
        fired.add(name)
        target = next(
            g.target
            for g in MODEL.transition_map()[mode.name].guards
            if g.name == name and g.enabled(x, u0 + t_dom * du * (1 + 1e-9))
        )
        # Just past the edge the corner slides the way the friction then opposes.
        assert target == ("plate.corner0.L" if name == "cone_left_edge" else "plate.corner0.R")
    assert fired == {"cone_left_edge", "cone_right_edge"}


def test_touchdown_witness_is_the_corner_height_over_the_plate():
    x = MODEL.place("flight", (0.55, 0.5, 0.3), s=0.01, tilt=0.2)
    x[4] += 0.02
    for c in range(4):
        R = np.array([[math.cos(x[5]), -math.sin(x[5])], [math.sin(x[5]), math.cos(x[5])]])
        p = x[3:5] + R @ MODEL.corner_offsets[c] - x[0:2]
        height = -math.sin(x[2]) * p[0] + math.cos(x[2]) * p[1]
        assert MODEL.witnesses("flight", x, np.zeros(3))[f"plate_touchdown_c{c}"] == pytest.approx(
            height
        )


def _landing_state(rng, surface, corner, hand_velocity):
    # A corner on the surface with the block in flight approaching it.
    mode = ContactMode(surface, "corner", corner, "F")
    pose = (0.55, 0.5, 0.0) if surface == "plate" else HOME
    x = MODEL.place(mode, pose, hand_velocity, s=0.05 if surface == "ledge" else 0.0,
                    tilt=rng.uniform(0.1, 1.4))  # fmt: skip
    v_s = MODEL.surface_state(surface, x)[2]
    x[9:11] = v_s + rng.normal(size=2) * 0.5
    x[10] = v_s[1] - abs(x[10] - v_s[1]) - 0.05
    x[11] = rng.normal() * 3.0
    return x


def test_plastic_corner_impact_conserves_angular_momentum_about_the_contact():
    rng = np.random.default_rng(5)
    for _ in range(30):
        x = _landing_state(rng, "ledge", 0, (0.0, 0.0, 0.0))
        impact = MODEL.transition_map()["ledge.impact"]
        guard = impact.select_guard(x, None)
        x_plus = guard.reset(x, None)
        if guard.target == "ledge.corner0.F":
            r = MODEL.corner_offsets[0]
            R = np.array([[math.cos(x[5]), -math.sin(x[5])], [math.sin(x[5]), math.cos(x[5])]])
            d = x[3:5] - (x[3:5] + R @ r)  # contact -> centre
            Hc = MODEL.inertia * x[11] + MODEL.mass * (d[0] * x[10] - d[1] * x[9])
            ke = 0.5 * x_plus[9:12] @ MODEL.M @ x_plus[9:12]
            assert ke == pytest.approx(Hc**2 / (2 * (MODEL.inertia + MODEL.mass * d @ d)), rel=1e-9)
            np.testing.assert_allclose(MODEL.corner_terms("ledge", 0, x_plus)[1], 0.0, atol=1e-12)


@pytest.mark.parametrize("surface", ["plate", "ledge"])
def test_no_energy_gained_through_impact_resets(surface):
    rng = np.random.default_rng(6)
    targets = set()
    impact = MODEL.transition_map()[f"{surface}.impact"]
    for _ in range(150):
        v_hand = (rng.normal(), rng.normal(), 0.0) if surface == "plate" else (0.0, 0.0, 0.0)
        x = _landing_state(rng, surface, int(rng.integers(4)), v_hand)
        guard = impact.select_guard(x, None)
        targets.add(guard.target.split(".")[-1])
        x_plus = guard.reset(x, None)
        assert MODEL.relative_kinetic_energy(surface, x_plus) <= MODEL.relative_kinetic_energy(
            surface, x
        ) * (1 + 1e-12)
        if guard.target != "flight":
            np.testing.assert_allclose(
                MODEL.constraint_residual(guard.target, x_plus)[1::2], 0.0, atol=1e-9
            )
    assert {"F", "L", "R"} <= targets  # sticking and sliding impacts exercised


def test_catch_from_rolling_into_a_fixed_face_stops_the_block_on_the_plate():
    # Rolling about corner 0 (FN), tilted back towards face 0 and just landing: the catch.
    x = MODEL.place("FN", (0.55, 0.5, 0.1), (0.2, -0.1, 0.5), s=-0.02, tilt=1e-12, tilt_rate=-2.0)
    assert MODEL.touching("plate", x) == (0, 1)
    guard = MODEL.transition_map()["plate.impact"].select_guard(x, None)
    assert guard.target == "plate.face0.F"
    x_plus = guard.reset(x, None)
    assert MODEL.relative_kinetic_energy("plate", x_plus) < MODEL.relative_kinetic_energy(
        "plate", x
    )
    # After a catch the block moves with the plate: every corner's velocity relative to it is 0.
    for c in range(4):
        np.testing.assert_allclose(MODEL.corner_terms("plate", c, x_plus)[1], 0.0, atol=1e-12)


def test_transition_map_edges_and_kinds():
    tm = MODEL.transition_map()
    assert len(tm.names) == 53
    ff = tm["plate.face0.F"]
    kinds = {(g.name, g.target): g.kind for g in ff.guards}
    assert kinds[("corner_lifts_c1", "plate.corner0.F")] == "controlled"
    assert kinds[("cone_left_edge", "plate.face0.L")] == "partially_controlled"
    flight = {(g.target, g.transition) for g in tm["flight"].guards}
    assert flight == {("plate.impact", "impact"), ("ledge.impact", "impact")}
    assert all(g.kind == "state_determined" for g in tm["ledge.corner2.F"].guards)
    # Corner 1 lands while rolling about corner 0: a catch onto face 0 or a pivot switch.
    assert set(MODEL.impact_targets("FN", "touchdown_c1")) == {
        f"plate.{f}.{s}" for f in ("face0", "corner1") for s in "FLR"}  # fmt: skip
    assert "plate.face3.F" in MODEL.impact_targets("FN", "touchdown_c3")
    assert tm.reachable("plate.face0.F") >= {"ledge.face2.F", "flight"}


def test_parameters_and_ledge_clearance():
    assert P.gravity == pytest.approx(9.81 * math.sin(math.radians(24)))
    np.testing.assert_allclose(HOME, [0.55, 0.4 * math.sin(math.pi / 3) + 0.15, 0.0], atol=1e-12)
    assert MODEL.inertia == pytest.approx(0.1 * (0.06**2 + 0.03**2) / 12)
    assert P.arm_reach() == pytest.approx(0.75 + math.hypot(0.15, 0.1875))
    assert P.ledge_distance() == pytest.approx(1.20)
    with pytest.raises(OptionsError, match=r"block_task\.ledge"):
        BlockModel(BlockTaskParams(ledge=LedgeParams(x_min=0.9)))
    with pytest.raises(OptionsError, match=r"block_task\.block\.mu:"):
        BlockModel(BlockTaskParams(block=BlockParams(mu=-1)))
    with pytest.raises(OptionsError, match=r"block_task\.block\.mass:"):
        BlockModel(BlockTaskParams(block=BlockParams(mass=float("nan"))))
    with pytest.raises(OptionsError, match=r"block_task\.ledge\.x_max"):
        BlockModel(BlockTaskParams(ledge=LedgeParams(x_max=1.0)))


def test_named_errors_on_bad_arguments():
    with pytest.raises(BlockError, match="mode"):
        parse_mode("plate.corner9.F")
    with pytest.raises(BlockError, match="mode"):
        parse_mode("XY")
    with pytest.raises(BlockError, match="x: expected 12"):
        MODEL.solve("FF", np.zeros(5), np.zeros(3))
    with pytest.raises(BlockError, match="u: must be finite"):
        MODEL.solve("FF", np.zeros(12), [np.nan, 0, 0])
    assert issubclass(BlockError, RollingDrakeError)


def test_station_hand_input_inverts_rd6_mapping():
    rng = np.random.default_rng(7)
    for _ in range(5):
        x, u = rng.normal(size=12), rng.normal(size=3)
        a_h = station_hand_input(x, u)
        twist = body_twist_from_table_velocity(x[2], (x[8], x[6], x[7]))
        np.testing.assert_allclose(table_acceleration_from_body(x[2], twist, a_h),
                                   [u[2], u[0], u[1]], atol=1e-12)  # fmt: skip
