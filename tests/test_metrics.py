"""Time-to-accuracy metrics (softarm_gym.evaluation.metrics) against hand-worked traces and closed forms."""

import math

import numpy as np
import pytest

from softarm_gym.evaluation import metrics as m

P = 0.05  # the rig's control period, s


def test_settling_time_is_the_start_of_the_last_run_within_the_tolerance():
    # samples at 0.05, 0.10, ...: within from the 4th sample (index 3) on, after an excursion at index 2
    trace = [0.9, 0.2, 0.6, 0.2, 0.1, 0.1]
    assert m.settling_time(trace, P, 0.25) == pytest.approx(4 * P)
    assert m.settling_time([0.1, 0.1], P, 0.25) == pytest.approx(P)  # within from the first sample
    assert m.settling_time(trace[:3], P, 0.25) == math.inf  # ends outside: censored
    assert m.settling_time([0.1, np.nan, 0.1], P, 0.25) == pytest.approx(3 * P)  # a fault is outside
    assert m.settling_time([0.1, 0.1, np.nan], P, 0.25) == math.inf
    assert m.settling_time([0.25], P, 0.25) == pytest.approx(P)  # the tolerance itself is within
    # position and rotation together: the later of the two
    assert m.settling_time([0.1, 0.1, 0.1], P, 0.25, ([9.0, 1.0, 1.0], 2.0)) == pytest.approx(2 * P)


def test_an_exponential_approach_settles_when_the_closed_form_says():
    # e(t) = e0 exp(-t / tau) crosses x at t = tau ln(e0 / x); the first sample past it is the settling time
    e0, tau, x = 3.0, 0.8, 0.25
    t = P * np.arange(1, 201)
    crossing = tau * math.log(e0 / x)
    assert m.settling_time(e0 * np.exp(-t / tau), P, x) == pytest.approx(math.ceil(crossing / P) * P)
    assert m.error_integral(e0 * np.exp(-t / tau), P) == pytest.approx(e0 * tau, rel=0.05)  # the integral, 0..inf


def test_success_curve_restricted_mean_and_median_with_censoring():
    times = np.array([1.0, 2.0, 3.0, math.inf])  # one never settles within the 10 s episode
    assert m.success_by_time(times, [0.5, 1.0, 2.5, 10.0]).tolist() == [0.0, 0.25, 0.5, 0.75]
    assert m.restricted_mean(times, 10.0) == pytest.approx((1 + 2 + 3 + 10) / 4)  # censored at the horizon
    assert m.median_time(times) == pytest.approx(2.5)
    assert m.median_time([1.0, math.inf, math.inf]) == math.inf  # half or more never settle: no median
    # the restricted mean is the area above the success curve up to the horizon (Kaplan-Meier, no early censoring)
    grid = np.linspace(0.0, 10.0, 100_001)
    area = np.trapezoid(1.0 - m.success_by_time(times, grid), grid)
    assert area == pytest.approx(m.restricted_mean(times, 10.0), abs=1e-3)
    with pytest.raises(ValueError, match="no cases"):
        m.restricted_mean([], 10.0)


def test_error_integral_and_the_floor_rule():
    assert m.error_integral([1.0, 2.0, np.nan], P) == pytest.approx((1 + 2 + m.FAULT_CM) * P)
    assert m.allowed([0.1, 0.3, 0.25], 0.25).tolist() == [True, False, True]
    traces = np.array([[0.3, 0.2, 0.1], [0.3, 0.3, 0.3]])
    assert m.settling_times(traces, P, 0.25).tolist() == [pytest.approx(2 * P), math.inf]
