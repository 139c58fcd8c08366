"""Drive cylinder (Eqs. 1-4, Table I) and inner PID against independent references."""

from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from softarm_gym.params import CylinderParams, PIDGains
from softarm_gym.physics.drive import DriveBank, continuous_matrices, quantize

C = CylinderParams()


def voltage_profile(t):
    """A profile that stays inside the stroke: push, hold low, pull back partly."""
    if t < 0.3:
        return 6.0
    if t < 0.6:
        return 1.5 * np.sin(2 * np.pi * 3 * t)
    return -2.0


def rhs_from_paper(t, s, e):
    """Eqs. 1-4 written out independently of the module's matrices."""
    x, v, p1, p2 = s
    force = -(C.force_constant * C.back_emf / C.motor_resistance) * v + C.force_constant / C.motor_resistance * e
    return [
        v,
        (force - p2 * C.piston_area) / C.piston_mass,  # (1), (4)
        (p2 - p1) / (C.tube_resistance * (C.channel_compliance + C.fluid_compliance)),  # (2)
        (C.piston_area * v + (p1 - p2) / C.tube_resistance) / C.fluid_compliance,  # (3)
    ]


def test_voltage_response_matches_solve_ivp():
    dt, n = 1e-3, 800
    bank = DriveBank(C, PIDGains(period=dt), 1)
    state = np.zeros(4)
    ours, ref = [], []
    for i in range(n):
        e = voltage_profile(i * dt)
        bank.run_voltages([e], 1)
        sol = solve_ivp(
            rhs_from_paper, (0, dt), state, args=(e,), method="Radau", rtol=1e-11, atol=[1e-13, 1e-11, 1e-7, 1e-7]
        )
        state = sol.y[:, -1]
        ours.append(bank.state[:, 0].copy())
        ref.append(state.copy())
    ours, ref = np.array(ours), np.array(ref)
    assert 0 < ours[:, 0].max() < C.stroke  # never touched a stop: the linear model applies
    scale = np.max(np.abs(ref), axis=0)
    assert np.all(np.max(np.abs(ours - ref), axis=0) <= 1e-3 * scale)


def test_open_loop_eigenvalues_match_table_one():
    A, _ = continuous_matrices(C)
    eig = np.sort(np.linalg.eigvals(A).real)
    np.testing.assert_allclose(eig[:3], [-1.27e4, -31.8, -0.10], rtol=0.04)
    assert abs(eig[3]) < 1e-9
    # the motor pole in closed form: -gamma p / (m_p R_m)
    assert eig[0] == pytest.approx(-C.force_constant * C.back_emf / (C.piston_mass * C.motor_resistance), rel=1e-3)


def hold(target, seconds, gains=None, n=1, params=C):
    gains = gains or PIDGains()
    bank = DriveBank(params, gains, n)
    xs = []
    for _ in range(round(seconds / gains.period)):
        bank.run_pid(np.full(n, target), 1)
        xs.append(bank.position[0])
    return bank, np.array(xs)


@pytest.mark.parametrize("x", [0.01, 0.03, 0.05])
def test_steady_state_pressure(x):
    bank, _ = hold(x, 60.0)
    expected = C.piston_area * bank.position[0] / (C.channel_compliance + 2 * C.fluid_compliance)
    assert bank.position[0] == pytest.approx(x, abs=2e-5)
    assert bank.channel_pressure[0] == pytest.approx(expected, rel=1e-3)
    assert bank.cylinder_pressure[0] == pytest.approx(expected, rel=1e-3)
    if x == 0.05:
        assert bank.channel_pressure[0] == pytest.approx(16.3e3, rel=0.01)


def test_pid_step_10mm_overshoot_and_settling():
    _, xs = hold(0.010, 2.0)
    overshoot = (xs.max() - 0.010) / 0.010
    outside = np.nonzero(np.abs(xs - 0.010) > 0.02 * 0.010)[0]
    settle = (outside[-1] + 1) * 1e-3
    assert overshoot < 0.05
    assert settle < 1.0


def test_anti_windup_limits_overshoot_after_long_saturation():
    _, xs = hold(0.045, 3.0)  # saturated for over a second
    assert (xs.max() - 0.045) / 0.045 < 0.05
    no_aw = PIDGains()
    # without anti-windup the same step overshoots: emulate by disabling the clamp
    bank = DriveBank(C, no_aw, 1)
    integral, peak = 0.0, 0.0
    for _ in range(3000):
        err = 0.045 - bank.position[0]
        integral += err * 1e-3
        bank.run_voltages([np.clip(no_aw.kp * err + no_aw.ki * integral, -12, 12)], 1)
        peak = max(peak, bank.position[0])
    assert peak > xs.max()


def test_hard_stops_hold_and_conserve_volume():
    bank = DriveBank(C, PIDGains(), 2)
    bank.run_voltages([12.0, -12.0], 3000)
    assert bank.position[0] == C.stroke and bank.velocity[0] == 0.0
    assert bank.position[1] == 0.0
    s = bank.state
    volume = (C.channel_compliance + C.fluid_compliance) * s[2] + C.fluid_compliance * s[3]
    np.testing.assert_allclose(volume, C.piston_area * s[0], rtol=1e-9, atol=1e-15)


def test_voltage_saturates():
    free = DriveBank(C, PIDGains(), 1)
    over = DriveBank(C, PIDGains(), 1)
    free.run_voltages([12.0], 100)
    over.run_voltages([1e6], 100)
    np.testing.assert_array_equal(free.state, over.state)
    assert free.velocity[0] == pytest.approx(12 / C.back_emf, rel=0.05)  # no-load speed ~37 mm/s


def test_feedback_quantization_12_bit():
    gains = replace(PIDGains(), feedback_bits=12)
    fb = quantize([0.0, 0.0123456, 0.05], C.stroke, 12)
    counts = fb / C.stroke * 4095
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-9)
    assert np.all(np.abs(fb - [0.0, 0.0123456, 0.05]) <= C.stroke / 4095 / 2 + 1e-15)
    _, xs = hold(0.02, 2.0, gains)
    assert abs(xs[-1] - 0.02) < 2 * C.stroke / 4095
    assert quantize([0.1], C.stroke, None)[0] == 0.1


def test_parameters_validate():
    with pytest.raises(ValueError, match="piston_area"):
        CylinderParams(piston_area=-1.0)
    with pytest.raises(ValueError, match="feedback_bits"):
        PIDGains(feedback_bits=0)


def test_whole_period_equals_tick_by_tick():
    """run_pid(r, 50) is the same computation as 50 single ticks (the env uses whole periods)."""
    rng = np.random.default_rng(0)
    a, b = DriveBank(C, PIDGains(), 12), DriveBank(C, PIDGains(), 12)
    for _ in range(40):
        r = rng.uniform(0, C.stroke, 12)
        hist = a.run_pid(r, 50)
        single = np.array([b.run_pid(r, 1)[0] for _ in range(50)])
        np.testing.assert_array_equal(hist, single)
    np.testing.assert_array_equal(a.state, b.state)


def test_bad_drive_commands_raise():
    bank = DriveBank(C, PIDGains(), 12)
    bank.run_pid(np.full(12, 0.01), 20)
    before = (bank.state.copy(), bank.integral.copy(), bank.last_feedback.copy())
    command = np.full(12, 0.01)
    command[7] = np.nan
    with pytest.raises(ValueError, match="finite"):
        bank.run_pid(command, 1)
    for now, then in zip((bank.state, bank.integral, bank.last_feedback), before, strict=False):
        np.testing.assert_array_equal(now, then)  # a refused command changes nothing
    with pytest.raises(ValueError, match="12 finite"):
        bank.run_voltages(np.zeros(3), 1)
