import math

import numpy as np
import pytest

from quadmpc.trajectories import Circle, Helix, Hover, Lemniscate, Trajectory


@pytest.mark.parametrize("traj", [Circle(), Helix(), Lemniscate(), Circle(radius=3, frequency=0.1)])
def test_derivatives_match_central_differences(traj):
    h = 1e-4
    for t in np.linspace(0.3, 95.0, 17):
        pos, vel, acc = traj.kinematics(t)
        p_plus, v_plus, _ = traj.kinematics(t + h)
        p_minus, v_minus, _ = traj.kinematics(t - h)
        assert np.allclose((p_plus - p_minus) / (2 * h), vel, atol=1e-7)
        assert np.allclose((v_plus - v_minus) / (2 * h), acc, atol=1e-7)


def test_paper_circle_and_helix_values():
    c, hx = Circle(), Helix()
    expected = [2 * math.cos(0.5 * math.pi), 2 * math.sin(0.5 * math.pi), 5.0]
    assert np.allclose(c.kinematics(10.0)[0], expected)
    assert hx.kinematics(100.0)[0][2] == pytest.approx(25.0)
    assert hx.kinematics(0.0)[0][2] == pytest.approx(5.0)


@pytest.mark.parametrize("traj", [Circle(), Helix(), Lemniscate()])
def test_heading_yaw_is_continuous_and_is_the_heading(traj):
    t = np.arange(0.0, 100.0, 0.1)
    yaw = np.array([traj.yaw_at(ti) for ti in t])
    assert np.max(np.abs(np.diff(yaw))) < 0.2  # no 2 pi jumps
    for ti, y in zip(t[::37], yaw[::37]):
        _, vel, _ = traj.kinematics(ti)
        assert math.cos(y) == pytest.approx(vel[0] / math.hypot(vel[0], vel[1]), abs=1e-12)
        assert math.sin(y) == pytest.approx(vel[1] / math.hypot(vel[0], vel[1]), abs=1e-12)


def test_circle_heading_turns_two_and_a_half_times():
    c = Circle()
    assert c.yaw_at(100.0) - c.yaw_at(0.0) == pytest.approx(2.5 * 2 * math.pi, abs=1e-9)


def test_constant_yaw_option_and_hover():
    assert Circle(yaw=0.4).yaw_at(33.0) == 0.4
    h = Hover(x=1, y=2, altitude=3, yaw=0.2)
    pos, vel, acc = h.kinematics(5.0)
    assert list(pos) == [1, 2, 3] and not vel.any() and not acc.any()
    assert h.sample(5.0).yaw == 0.2


def test_user_trajectory_needs_only_kinematics():
    class Line(Trajectory):
        def kinematics(self, t):
            t = np.asarray(t, float)
            one = 1.0 + 0 * t
            position = np.array([0.5 * t, 0 * t, 5 * one])
            return position, np.array([0.5 * one, 0 * t, 0 * t]), np.zeros((3,) + t.shape)

    s = Line().sample(2.0)
    assert s.position[0] == pytest.approx(1.0) and s.yaw == pytest.approx(0.0)


@pytest.mark.parametrize("traj", [Circle(), Helix(), Lemniscate()])
def test_yaw_rate_matches_differences_of_yaw(traj):
    h = 1e-5
    for t in np.linspace(0.5, 90.0, 13):
        numeric = (traj.yaw_at(t + h) - traj.yaw_at(t - h)) / (2 * h)
        assert traj.yaw_rate_at(t) == pytest.approx(numeric, abs=1e-6)


@pytest.mark.parametrize("traj", [Circle(), Helix(), Lemniscate(frequency=0.2), Hover(),
                                  Circle(yaw=0.4), Hover(x=1.0, yaw=-2.0)])
def test_the_table_gives_what_the_instants_give(traj):
    """A compiled flight's reference table equals the one-instant calls, yaw branch included
    (over 2.5 laps of the circle, 20 of the fast lemniscate)."""
    times = np.arange(1011) * 0.1
    kinematics, yaw, yaw_rate = traj.table(times)
    for i in range(0, times.size, 37):
        s = traj.sample(times[i])
        assert np.allclose(kinematics[i], np.concatenate([s.position, s.velocity,
                                                          s.acceleration]), rtol=0, atol=1e-12)
        assert yaw[i] == pytest.approx(traj.yaw_at(times[i]), abs=1e-12)
        assert yaw_rate[i] == pytest.approx(traj.yaw_rate_at(times[i]), abs=1e-12)
    assert np.all(np.abs(np.diff(yaw)) < math.pi)  # one continuous branch
