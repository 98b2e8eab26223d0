"""The reference between, before and after its points: one rule (``PointStream``), pure."""

import math

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from uwmanip_control.supervision.reference import (PointStream, reach_time, ReferenceTracker,
                                                   rest,
                                                   stop_time, STOP_TIME_MAX, STOP_TIME_MIN)
from uwmanip_control.supervision.samples import ReferencePoint

speeds = st.floats(-6.07, 6.07)
accels = st.floats(-100.0, 100.0)


def quintic(coef, t):
    """(p, v, a) of sum coef[k] t^k at t."""
    p = sum(c * t ** k for k, c in enumerate(coef))
    v = sum(k * c * t ** (k - 1) for k, c in enumerate(coef) if k)
    a = sum(k * (k - 1) * c * t ** (k - 2) for k, c in enumerate(coef) if k > 1)
    return p, v, a


def point(t, p, v, a):
    return ReferencePoint(t, [p], [v], [a])


@settings(max_examples=300, deadline=None)
@given(v=speeds, a=accels, horizon=st.floats(0.001, 1.0), stop=st.floats(0.0, 1.0),
       ahead=st.booleans())
def test_the_stop_never_goes_further_than_the_stop_distance(v, a, horizon, stop, ahead):
    pt = ReferencePoint(0.0, [0.0], [v], [a], ahead)
    h = 0.0 if ahead else reach_time(v, a, horizon, stop / 2)
    T = stop_time(v + a * h, a, stop - abs(v) * h - abs(a) * h * h / 2)
    assert h <= horizon and STOP_TIME_MIN <= T <= STOP_TIME_MAX
    worst = 0.0
    for s in np.concatenate([np.linspace(0.0, h, 50), h + np.linspace(0.0, 1.5 * T, 400)]):
        worst = max(worst, abs(rest(pt, float(s), horizon, stop)[0][0]))
    # (a joint at full speed with no room stops in STOP_TIME_MIN: |v| T / 2 further)
    assert worst <= max(stop, stop / 2 + (abs(v) + abs(a) * h) * STOP_TIME_MIN / 2 +
                        abs(a) * STOP_TIME_MIN ** 2 / 20) + 1e-12
    _, v_end, a_end = rest(pt, h + T, horizon, stop)
    assert abs(v_end[0]) < 1e-12 and abs(a_end[0]) < 1e-12


@given(v=speeds, a=accels, ahead=st.booleans())
def test_the_stop_is_smooth_from_the_point_to_rest(v, a, ahead):
    """p, v and a continuous at the point, at the start of the stop and at rest; the jerk
    bounded by 5.77 |v| / T^2 + 6 |a| / T (no torque step in the law)."""
    pt = ReferencePoint(0.0, [0.3], [v], [a], ahead)
    p0, v0, a0 = rest(pt, 0.0, 0.1, 0.03)
    assert p0[0] == pytest.approx(0.3, abs=1e-12) and v0[0] == pytest.approx(v, abs=1e-9)
    assert a0[0] == pytest.approx(a, abs=1e-9)
    h = 0.0 if ahead else reach_time(v, a, 0.1, 0.015)
    T = stop_time(v + a * h, a, 0.03 - abs(v) * h - abs(a) * h * h / 2)
    ts = h + np.linspace(0.0, T, 2001)
    acc = np.array([rest(pt, float(t), 0.1, 0.03)[2][0] for t in ts])
    jerk = np.abs(np.diff(acc)) / (ts[1] - ts[0])
    assert np.max(jerk) <= (5.78 * abs(v + a * h) / T ** 2 + 6.0 * abs(a) / T) * 1.01 + 1e-9


def test_between_points_of_a_stream_stamped_as_published_it_is_the_extrapolation():
    """100 Hz points at 0.6 rad/s: the 10 ms to the next point are inside the horizon's
    shortened extrapolation (0.015 rad / 0.6 rad/s = 25 ms), exact to second order."""
    pt = point(0.0, 0.1, 0.6, -0.3)
    for s in (0.001, 0.005, 0.01, 0.02):
        p, v, a = rest(pt, s, 0.1, 0.03)
        assert p[0] == pytest.approx(0.1 + 0.6 * s - 0.15 * s * s, abs=1e-15)
        assert v[0] == pytest.approx(0.6 - 0.3 * s, abs=1e-15) and a[0] == -0.3


@given(v=speeds, a=accels)
def test_the_rest_is_continuous_at_the_point_and_second_order_at_first(v, a):
    pt = point(0.0, 0.3, v, a)
    p, vv, aa = rest(pt, 0.0, 0.1, 0.03)
    assert p[0] == pytest.approx(0.3, abs=1e-12) and vv[0] == pytest.approx(v, abs=1e-9)
    assert aa[0] == pytest.approx(a, abs=1e-9)


@settings(max_examples=100, deadline=None)
@given(coef=st.lists(st.floats(-3.0, 3.0), min_size=6, max_size=6),
       t0=st.floats(-5.0, 5.0), T=st.floats(0.005, 0.5), f=st.floats(0.0, 1.0))
def test_between_two_points_is_exact_for_a_quintic(coef, t0, T, f):
    """The quintic through both points' p, v, a: any quintic plan is reproduced."""
    stream = PointStream(0.1, 0.03, [point(t0, *quintic(coef, 0.0)),
                                     point(t0 + T, *quintic(coef, T))])
    p, v, a = stream.at(t0 + f * T)
    want = quintic(coef, f * T)
    scale = 1.0 + sum(abs(c) for c in coef)
    assert p[0] == pytest.approx(want[0], abs=1e-9 * scale)
    assert v[0] == pytest.approx(want[1], abs=1e-7 * scale / T)
    assert a[0] == pytest.approx(want[2], abs=1e-5 * scale / T ** 2)


def test_a_sampled_sine_is_followed_between_and_rests_after_the_last():
    """The trajectory node's stream: a sine sampled at 100 Hz, 0.3 s ahead."""
    stamps = np.arange(0.0, 2.0, 0.01)
    stream = PointStream(0.1, 0.03, [point(t, 0.6 * math.sin(t), 0.6 * math.cos(t),
                                           -0.6 * math.sin(t)) for t in stamps])
    for t in np.linspace(0.0, stamps[-1], 997):
        assert stream.at(float(t))[0][0] == pytest.approx(0.6 * math.sin(t), abs=1e-10)
    last = stream.last
    end = stream.at(stamps[-1] + 5.0)
    assert abs(end[0][0] - last.p[0]) <= 0.03 + 1e-12 and abs(end[1][0]) < 1e-9


def test_before_the_first_point_it_goes_back_at_most_the_horizon():
    stream = PointStream(0.05, 0.03, [point(1.0, 0.2, 1.0, 0.0)])
    assert stream.at(0.99)[0][0] == pytest.approx(0.19)
    assert stream.at(0.0)[0][0] == pytest.approx(0.15)  # 0.05 s back, no further


def test_a_point_at_or_before_the_last_replaces_the_future_from_its_time():
    stream = PointStream(0.1, 0.03, [point(t, t, 1.0, 0.0) for t in (0.0, 0.1, 0.2, 0.3)])
    assert stream.add(point(0.15, 5.0, 0.0, 0.0))  # a new plan from 0.15 s on
    assert len(stream) == 3 and stream.last.p == [5.0]
    assert stream.at(0.05)[0][0] == pytest.approx(0.05)  # the old plan before it
    stream.forget_before(0.12)
    assert len(stream) == 2 and stream.first.stamp == 0.1  # one at or before 0.12 s stays


def test_a_horizon_of_zero_holds_the_last_point():
    stream = PointStream(0.0, 0.03, [point(0.0, 0.4, 1.0, 2.0)])
    assert stream.at(3.0) == ([0.4], [0.0], [0.0])


def _sine_plan(tracker, t_from, t_to, now, ahead=True):
    for t in np.arange(t_from, t_to, 0.01):
        tracker.offer(ReferencePoint(float(t), [0.6 * math.sin(t)], [0.6 * math.cos(t)],
                                     [-0.6 * math.sin(t)], ahead), now)


def test_a_stream_published_ahead_that_stops_slows_along_its_plan_to_its_last_point():
    """The trajectory node killed at the sine's peak speed with 0.5 s of plan sent: after
    ``stall`` of silence the reference slows along the plan, from the latest time a preview
    evaluated, and rests exactly at the last point; smooth, decelerating at about
    1.875 v / T."""
    tr = ReferenceTracker(timeout=0.5, stall=0.1, join_first=False)
    _sine_plan(tr, 0.0, 0.505, now=100.0)  # 0.5 s ahead of the first sample, then silence
    lead = 0.23
    trace, seen = [], {}
    for k in range(150):
        t = k * 0.01
        (p, v, a), _ = tr.at(t, [0.0], 100.0 + t)
        ahead = tr.ahead(t + lead)
        seen[round(t + lead, 6)] = ahead[0][0]
        trace.append((t, p[0], v[0], a[0]))
        if round(t, 6) in seen:  # a time a preview saw earlier: the same value now
            assert p[0] == pytest.approx(seen[round(t, 6)], abs=1e-12)
    t, p, v, a = (np.array(x) for x in zip(*trace))
    last = 0.6 * math.sin(0.5)
    assert tr.stops == 1
    assert p[-1] == pytest.approx(last, abs=1e-12) and abs(v[-1]) < 1e-12
    assert np.all(p <= last + 1e-12)  # never past the last point
    assert np.max(np.abs(np.diff(p))) <= 0.6 * 0.01 + 1e-9  # no step
    assert np.max(np.abs(np.diff(v))) <= 0.1  # smooth: 7.5 rad/s^2 at most here
    assert np.max(np.abs(a)) < 2.0 * 1.875 * 0.6 * math.cos(0.33) / (2 * (0.5 - 0.33))


def test_a_stream_that_comes_back_after_a_stall_is_joined_without_a_step():
    tr = ReferenceTracker(timeout=0.5, stall=0.05, join_first=False)
    _sine_plan(tr, 0.0, 0.305, now=100.0)
    prev = None
    for k in range(100):
        t = k * 0.01
        if k == 12:  # 0.12 s of silence (a stalled publisher), then the plan again
            _sine_plan(tr, 0.31, t + 0.3, now=100.0 + t)
        elif k > 12:
            _sine_plan(tr, t + 0.295, t + 0.305, now=100.0 + t)
        (p, v, a), _ = tr.at(t, [0.0], 100.0 + t)
        if prev is not None:
            assert abs(p[0] - prev[0]) <= 0.6 * 0.01 + 1e-6 and abs(v[0] - prev[1]) < 0.05
        prev = (p[0], v[0])
    assert tr.stops == 1 and p[0] == pytest.approx(0.6 * math.sin(t), abs=1e-6)


def test_a_stream_stamped_as_published_stops_after_its_last_point_within_the_distance():
    """No plan ahead: no room to slow along, the stop after the last point stands."""
    tr = ReferenceTracker(timeout=0.5, stall=0.05, join_first=False)
    for k in range(50):
        t = k * 0.01
        _sine_plan(tr, t, t + 0.005, now=100.0 + t, ahead=False)
        tr.at(t + 0.005, [0.0], 100.0 + t)
    for k in range(100):
        (p, v, _), _ = tr.at(0.5 + k * 0.01, [0.0], 100.5 + k * 0.01)
    assert tr.stops == 0
    assert abs(p[0] - 0.6 * math.sin(0.49)) <= 0.03 + 1e-12 and abs(v[0]) < 1e-9


def test_a_change_of_the_stop_distance_applies_to_the_points_held():
    tr = ReferenceTracker(timeout=0.5, stall=0.05, join_first=False)
    tr.offer(ReferencePoint(0.0, [0.0], [0.6], [0.0]), 100.0)
    tr.at(0.0, [0.0], 100.0)
    tr.configure(0.1, 0.01)  # ros2 param set /controller reference_stop_distance 0.01
    (p, v, _), _ = tr.at(2.0, [0.0], 100.01)
    assert tr.stop_distance == 0.01 and abs(p[0]) <= 0.01 + 1e-12 and abs(v[0]) < 1e-12


def test_a_motion_too_small_for_floats_is_extrapolated_over_the_whole_horizon():
    """v = 0 and a subnormal: v^2 + 2 a budget underflows to 0 (hypothesis found it)."""
    assert reach_time(0.0, 1.1125369292536007e-308, 1.0, 5e-309) == 1.0
