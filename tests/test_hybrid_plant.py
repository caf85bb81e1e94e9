"""PlanarHybridPlant: simulated transitions (slide to roll of a sphere-like disk, a dropped
ellipse that lands and comes to rest, bounces captured after finitely many impacts) and every
guard firing where its domain ends."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig

from rolling_drake.dynamics.planar_curve import EllipseCurve, PlanarRollingModel
from rolling_drake.hybrid import HybridError
from rolling_drake.hybrid.planar import (
    EDGE,
    FLIGHT,
    IMPACT,
    ROLLING,
    SLIDING_FORWARD,
    PlanarHybridModel,
)
from rolling_drake.systems.planar_hybrid_plant import PlanarHybridPlant

G = 9.81


def _simulate(model, mode, x, *, u=(0.0, 0.0, 0.0), accuracy=1e-10):
    plant = PlanarHybridPlant(model, initial_mode=mode)
    simulator = Simulator(plant)
    ApplySimulatorConfig(
        SimulatorConfig(integration_scheme="runge_kutta5", accuracy=accuracy), simulator
    )
    context = simulator.get_mutable_context()
    context.SetAccuracy(accuracy)  # the witnesses' isolation uses it
    plant.GetInputPort("hand_acceleration").FixValue(context, list(u))
    plant.set_state(context, mode, x)
    return plant, simulator, context


def _disk(r=0.05, mass=1.0, mu=0.3, **kw):
    """A circle with a solid sphere's inertia 2/5 m r^2."""
    rolling = PlanarRollingModel(EllipseCurve(r, r), mass, 0.4 * mass * r * r, mu_s=mu)
    return PlanarHybridModel(rolling, mu_k=mu, **kw)


def _assert_guards_fire_at_domain_ends(model, plant, context, u):
    """Each recorded transition out of a continuous mode happened where that guard's witness is
    zero (evaluated at the state before the reset, recovered from the entry state: the resets
    of these smooth transitions keep positions and velocities)."""
    history = plant.mode_history(context)
    checked = 0
    for before, after in zip(history[:-1], history[1:], strict=True):
        source = model.transition_map[before.mode]
        if source.instantaneous or after.guard in ("", "stick", "bounce", "released"):
            continue
        guard = next(g for g in source.guards if g.name == after.guard)
        x = np.array(after.state)
        if before.mode == FLIGHT:  # the impact changes velocities only
            value, scale = model.signed_distance(x), 1e-3
        else:
            value = guard.witness(x, u)
            scale = abs(guard.witness(np.array(before.state), u)) + 1e-9
        assert abs(value) <= 1e-6 * scale + 1e-9, (before.mode, after.guard, value)
        checked += 1
    return checked


def test_plant_ports_and_history():
    model = _disk()
    plant = PlanarHybridPlant(model, initial_mode=FLIGHT)
    assert plant.num_continuous_states() == 16
    assert plant.GetInputPort("hand_acceleration").size() == 3
    for name, size in (("object_pose", 3), ("object_state", 6), ("hybrid_state", 16), ("mode", 1)):
        assert plant.GetOutputPort(name).size() == size
    context = plant.CreateDefaultContext()
    x = model.from_free_body(np.zeros(6), [0.0, 0.2, 0.1, 0.0, 0.0, 0.0])
    plant.set_state(context, FLIGHT, x)
    np.testing.assert_allclose(plant.GetOutputPort("object_pose").Eval(context), [0.0, 0.2, 0.1])
    assert plant.GetOutputPort("mode").Eval(context)[0] == model.transition_map.index(FLIGHT)
    (record,) = plant.GetOutputPort("mode_history").Eval(context)
    assert record.mode == FLIGHT and record.time == 0.0
    with pytest.raises(HybridError, match="mode must be one of"):
        plant.set_state(context, IMPACT, x)
    with pytest.raises(HybridError, match="initial_mode"):
        PlanarHybridPlant(model, initial_mode="hovering")


def test_sphere_slides_then_rolls_at_the_analytic_time_and_speed():
    mu, v0, r = 0.3, 1.0, 0.05
    model = _disk(r=r, mu=mu, plate_width=4.0)
    x = np.zeros(16)
    x[12:16] = [0.0, -1.0, 0.0, v0]  # no spin, slipping forward at v0
    x = model.free_body_from_contact(x)
    plant, simulator, context = _simulate(model, SLIDING_FORWARD, x)
    simulator.AdvanceTo(0.4)
    modes = [(rec.mode, rec.guard) for rec in plant.mode_history(context)]
    assert modes == [(SLIDING_FORWARD, ""), (ROLLING, "slip_stopped")]
    entry = plant.mode_history(context)[1]
    t_roll = 2.0 * v0 / (7.0 * mu * G)
    assert entry.time == pytest.approx(t_roll, rel=1e-8)
    body = model.object_state(ROLLING, np.array(entry.state))
    assert body[3] == pytest.approx(5.0 * v0 / 7.0, rel=1e-8)
    assert body[5] == pytest.approx(5.0 * v0 / (7.0 * r), rel=1e-8)  # rolling: v = omega r
    # Rolling on at constant speed afterwards (a sphere on a level plate, no resistance).
    final = model.object_state(ROLLING, plant.state(context))
    assert final[3] == pytest.approx(5.0 * v0 / 7.0, rel=1e-8)
    # Energy: the friction work m g mu_k times the slip distance v0 t / 2... is the loss:
    # 1/2 m v0^2 - 1/2 (7/5) m (5 v0 / 7)^2 = m v0^2 / 7.
    e0 = model.energy(SLIDING_FORWARD, x)
    assert e0 - model.energy(ROLLING, plant.state(context)) == pytest.approx(v0**2 / 7, rel=1e-7)
    assert _assert_guards_fire_at_domain_ends(model, plant, context, np.zeros(3)) == 1


def test_dropped_ellipse_lands_rocks_and_comes_to_rest():
    a, c, mass = 0.08, 0.04, 0.3
    rolling = PlanarRollingModel(
        EllipseCurve(a, c), mass, mass * (a * a + c * c) / 4, mu_s=0.8, rolling_resistance=2e-3
    )
    model = PlanarHybridModel(rolling, mu_k=0.6, plate_width=0.6)
    x = model.from_free_body(np.zeros(6), [0.0, 0.15, 0.6, 0.0, 0.0, 0.0])
    plant, simulator, context = _simulate(model, FLIGHT, x, accuracy=1e-8)
    energies, angles = [], []
    for t in np.linspace(0.2, 6.0, 200):
        simulator.AdvanceTo(t)
        mode = plant.mode(context)
        assert mode == ROLLING
        energies.append(model.energy(mode, plant.state(context)))
        angles.append(model.object_pose_planar(mode, plant.state(context))[2])
    history = plant.mode_history(context)
    assert [rec.mode for rec in history] == [FLIGHT, IMPACT, ROLLING]
    # Touchdown when the lowest point reaches the plate: z_o - support(theta) = 0.
    touchdown = history[1].time
    support = math.hypot(a * math.sin(0.6), c * math.cos(0.6))
    assert touchdown == pytest.approx(math.sqrt(2 * (0.15 - support) / G), rel=1e-6)
    assert np.all(np.diff(energies) <= 1e-9)  # rolling resistance only dissipates
    rocking = np.diff(np.sign(np.diff(angles)))
    assert np.count_nonzero(rocking) >= 2  # it rocks back and forth before settling
    final = plant.state(context)
    body = model.object_state(ROLLING, final)
    assert abs(body[5]) < 1e-3 and abs(body[3]) < 1e-4
    assert body[1] == pytest.approx(c, abs=1e-5)  # resting on its flat side
    assert energies[-1] == pytest.approx(mass * G * c, rel=1e-4)
    assert _assert_guards_fire_at_domain_ends(model, plant, context, np.zeros(3)) == 1


def test_bounces_are_captured_after_finitely_many_impacts():
    """Poisson e = 0.5, a circle dropped without spin: each bounce leaves at e times the arrival
    speed until it is <= capture_speed (the Zeno policy), after ceil(log(capture/v0)/log e)
    impacts."""
    e, capture, height = 0.5, 0.1, 0.2
    model = _disk(mu=0.5, restitution=e, capture_speed=capture, plate_width=1.0)
    r = model.curve.a
    x = model.from_free_body(np.zeros(6), [0.0, r + height, 0.0, 0.0, 0.0, 0.0])
    plant, simulator, context = _simulate(model, FLIGHT, x)
    simulator.AdvanceTo(1.5)
    history = plant.mode_history(context)
    v0 = math.sqrt(2 * G * height)
    impacts = math.ceil(math.log(capture / v0) / math.log(e))
    assert [rec.guard for rec in history].count("touchdown") == impacts
    assert [rec.mode for rec in history][-1] == ROLLING
    assert [rec.guard for rec in history].count("bounce") == impacts - 1
    # The bounce times: the k-th flight lasts 2 e^k v0 / g.
    times = [rec.time for rec in history if rec.guard == "touchdown"]
    expected = [v0 / G + sum(2 * e**k * v0 / G for k in range(1, i + 1)) for i in range(impacts)]
    np.testing.assert_allclose(times, expected, rtol=1e-7)
    body = model.object_state(ROLLING, plant.state(context))
    np.testing.assert_allclose(body[3:], 0.0, atol=1e-9)
    assert _assert_guards_fire_at_domain_ends(model, plant, context, np.zeros(3)) == impacts
    # Energy: conserved in flight, each impact keeps e^2 of the kinetic energy at arrival.
    energies = [
        model.energy(rec.mode if rec.mode == ROLLING else FLIGHT, np.array(rec.state))
        for rec in history
    ]
    assert np.all(np.diff(energies) <= 1e-12)
    rest = model.mass * G * r
    kinetic = [energies[i] - rest for i, rec in enumerate(history) if rec.guard == "touchdown"]
    np.testing.assert_allclose(kinetic[:-1], [0.5 * model.mass * (e**k * v0) ** 2
                                              for k in range(1, impacts)], rtol=1e-6)  # fmt: skip


def test_tilting_plate_rolls_slides_and_sticks_where_the_guards_say():
    """A hand tilting at a constant angular acceleration: the disk rolls until the friction cone
    is left (exactly where |f_x| = mu_s f_z), then slides (f_x = -mu_k f_z sign(slip))."""
    mu = 0.05
    model = _disk(mu=mu, plate_width=2.0)
    x = model.free_body_from_contact(np.zeros(16))
    u = np.array([2.0, 0.0, 0.0])
    plant, simulator, context = _simulate(model, ROLLING, x, u=u)
    simulator.AdvanceTo(0.8)
    history = plant.mode_history(context)
    assert [rec.mode for rec in history][:2] == [ROLLING, SLIDING_FORWARD]
    entry = np.array(history[1].state)
    _, fx, fz = model.contact_wrench(ROLLING, entry, u)
    assert abs(fx) == pytest.approx(mu * fz, rel=1e-7)
    assert fx < 0.0  # beta > 0 lowers +x_h: friction holds the disk up-slope; it slips down
    _, fx_s, fz_s = model.contact_wrench(SLIDING_FORWARD, entry, u)
    assert fx_s == pytest.approx(-mu * fz_s, rel=1e-12)
    assert _assert_guards_fire_at_domain_ends(model, plant, context, u) >= 1
    after = plant.state(context)
    if plant.mode(context) == SLIDING_FORWARD:
        assert model.slip_velocity(after) > 0.0


def test_plate_turning_over_loses_the_contact_where_f_z_vanishes():
    """A plate turning at a constant rate: the disk rolls, slides, and leaves the plate where the
    normal force is zero (the f_z witness), then flies under gravity."""
    model = _disk(mu=3.0, plate_width=1.0)
    x = np.zeros(16)
    x[3] = 2.0  # w_sh_y [rad/s], constant (alpha = 0)
    x[12:16] = [0.0, 0.05, 0.0, 0.0]
    x = model.free_body_from_contact(x)
    plant, simulator, context = _simulate(model, ROLLING, x)
    simulator.AdvanceTo(1.2)
    history = plant.mode_history(context)
    guards = [rec.guard for rec in history]
    # The Coriolis force of the disk rolling down the turning plate unloads it: the cone is
    # left first (f_z -> 0 with f_x finite), then the normal force vanishes while sliding.
    assert [rec.mode for rec in history] == [ROLLING, SLIDING_FORWARD, FLIGHT]
    lost = history[guards.index("contact_lost")]
    source = history[guards.index("contact_lost") - 1].mode
    _, _, fz = model.contact_wrench(source, model.contact_from_free_body(np.array(lost.state)),
                                    np.zeros(3))  # fmt: skip
    assert abs(fz) < 1e-6 * model.mass * G
    assert _assert_guards_fire_at_domain_ends(model, plant, context, np.zeros(3)) >= 2
    # In flight the centre of mass moves as a projectile from the release.
    body = model.object_state(FLIGHT, plant.state(context))
    release = np.array(lost.state)
    dt = context.get_time() - lost.time
    assert body[3] == pytest.approx(release[9], rel=1e-12)
    assert body[4] == pytest.approx(release[10] - G * dt, rel=1e-9, abs=1e-9)
    assert body[5] == pytest.approx(release[11], rel=1e-12)


@pytest.mark.parametrize("mu", [0.05, 2.0])
def test_landing_with_forward_speed_rolls_at_five_sevenths(mu):
    """A sphere-like disk dropped without spin at v_x onto a level plate: every impulse acts at
    the contact point and gravity through it, so the angular momentum about the contact is
    m r v_x from the landing on, and rolling (I + m r^2) omega = m r v_x gives 5/7 v_x, through
    a sticking impact (mu = 2) or a sliding impact and a slide that stops (mu = 0.05)."""
    model = _disk(mu=mu, plate_width=4.0)
    r = model.curve.a
    x = model.from_free_body(np.zeros(6), [0.0, r + 0.1, 0.0, 1.0, 0.0, 0.0])
    plant, simulator, context = _simulate(model, FLIGHT, x)
    simulator.AdvanceTo(1.0)
    history = plant.mode_history(context)
    expected = [FLIGHT, IMPACT, ROLLING] if mu > 1 else [FLIGHT, IMPACT, SLIDING_FORWARD, ROLLING]
    assert [rec.mode for rec in history] == expected
    assert history[1].time == pytest.approx(math.sqrt(2 * 0.1 / G), rel=1e-7)
    body = model.object_state(ROLLING, plant.state(context))
    assert body[3] == pytest.approx(5.0 / 7.0, rel=1e-8)
    assert body[5] * r == pytest.approx(5.0 / 7.0, rel=1e-8)
    if mu < 1:  # the slide: friction mu g decelerates from the impact's exit speed to 5/7
        entry = model.object_state(SLIDING_FORWARD, np.array(history[2].state))
        slide = history[3].time - history[2].time
        assert slide == pytest.approx((entry[3] - 5.0 / 7.0) / (mu * G), rel=1e-7)
    assert _assert_guards_fire_at_domain_ends(model, plant, context, np.zeros(3)) >= 1


def test_rolling_off_the_edge_ends_the_run():
    model = _disk(mu=0.5, plate_width=0.4)
    x = np.zeros(16)
    x[12:16] = [0.0, 0.1, 10.0, 0.5]  # rolling at 0.5 m/s toward +x
    x = model.free_body_from_contact(x)
    plant, simulator, context = _simulate(model, ROLLING, x)
    status = simulator.AdvanceTo(1.0)
    assert status.reason() == status.ReturnReason.kReachedTerminationCondition
    assert "edge" in status.message()
    history = plant.mode_history(context)
    assert history[-1].mode == EDGE
    assert history[-1].time == pytest.approx(0.1 / 0.5, rel=1e-8)
    assert np.array(history[-1].state)[13] == pytest.approx(0.2, abs=1e-9)


def test_a_uniformly_moving_hand_changes_nothing_relative_to_it():
    """Galilean invariance through flight, a sliding impact, sliding and rolling: a hand moving
    at a constant velocity sees the same motion as a hand at rest."""
    model = _disk(mu=0.05, plate_width=4.0)
    r = model.curve.a
    runs = []
    for hand_velocity in ((0.0, 0.0), (0.3, -0.2)):
        hand = [0.0, 0.0, 0.0, 0.0, *hand_velocity]
        body = [0.0, r + 0.1, 0.0, 1.0 + hand_velocity[0], hand_velocity[1], 0.0]
        plant, simulator, context = _simulate(model, FLIGHT, model.from_free_body(hand, body))
        simulator.AdvanceTo(0.8)
        x = model.free_body_from_contact(plant.state(context))
        history = plant.mode_history(context)
        runs.append(([rec.mode for rec in history], [rec.time for rec in history], x))
    (modes0, times0, x0), (modes1, times1, x1) = runs
    assert modes0 == modes1 == [FLIGHT, IMPACT, SLIDING_FORWARD, ROLLING]
    np.testing.assert_allclose(times1, times0, rtol=1e-7)
    np.testing.assert_allclose(x1[12:16], x0[12:16], rtol=1e-7, atol=1e-9)  # contact motion
    np.testing.assert_allclose(x1[9:11] - [0.3, -0.2], x0[9:11], atol=1e-8)


def test_landing_on_the_plate_corner_ends_the_run():
    """Dropped past the plate's edge, the circle meets the corner (0.1, 0) when its centre is r
    from it: at z = sqrt(r^2 - 0.03^2); the run ends there (corner contact is not modelled)."""
    model = _disk(mu=0.5, plate_width=0.2)
    r, z0 = model.curve.a, 0.2
    x = model.from_free_body(np.zeros(6), [0.13, z0, 0.0, 0.0, 0.0, 0.0])
    plant, simulator, context = _simulate(model, FLIGHT, x)
    status = simulator.AdvanceTo(1.0)
    assert status.reason() == status.ReturnReason.kReachedTerminationCondition
    history = plant.mode_history(context)
    assert [rec.mode for rec in history] == [FLIGHT, IMPACT, EDGE]
    assert history[-1].guard == "edge_contact"
    z_hit = math.sqrt(r * r - 0.03**2)
    assert history[1].time == pytest.approx(math.sqrt(2 * (z0 - z_hit) / G), rel=1e-7)


def test_non_finite_input_is_named():
    model = _disk()
    plant, simulator, context = _simulate(
        model, FLIGHT, model.from_free_body(np.zeros(6), [0.0, 0.2, 0.0, 0.0, 0.0, 0.0])
    )
    plant.GetInputPort("hand_acceleration").FixValue(context, [0.0, math.nan, 0.0])
    with pytest.raises(HybridError, match="hand_acceleration is not finite"):
        simulator.AdvanceTo(0.1)
