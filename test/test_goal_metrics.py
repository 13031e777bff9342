"""Goal metrics on written-out responses (no ROS, no sim): each figure by its definition."""
import math

import numpy as np
import pytest

from blimp_learning.evaluation.goal_metrics import goal_metrics, goal_spans, parse_goals, schedule_metrics

T = np.arange(0.0, 40.0, 0.25)


def test_a_first_order_rise_to_the_goal():
    h = 0.5 * (1 - np.exp(-T / 2.0))            # from 0 to 0.5 m, time constant 2 s
    m = goal_metrics(T, h, 0.0, 40.0, 0.5)
    assert m.rise_time == pytest.approx(2.0 * math.log(10), abs=0.25)   # 90 % at τ ln 10
    assert m.overshoot == 0.0 and m.steady_error == pytest.approx(0.0, abs=1e-6)
    # within 5 cm of 0.5 from 0.45 on: τ ln 10 again (0.1 of the step left)
    assert m.settling_time == pytest.approx(2.0 * math.log(10), abs=0.25)
    assert m.rms == pytest.approx(np.sqrt(np.mean((h - 0.5) ** 2)))


def test_overshoot_steady_state_error_and_no_settling():
    h = np.where(T <= 5, T / 5 * 1.2, 0.92)     # up to 1.2 m at 5 s, then 0.92 m for good
    m = goal_metrics(T, h, 0.0, 40.0, 1.0)
    assert m.overshoot == pytest.approx(0.2)
    assert m.steady_error == pytest.approx(-0.08)
    assert math.isnan(m.settling_time)          # it ends 8 cm off: never within 5 cm to the end
    down = goal_metrics(T, -h, 0.0, 40.0, -1.0)   # the same downward: overshoot is past the goal below
    assert down.overshoot == pytest.approx(m.overshoot) and down.steady_error == pytest.approx(0.08)


def test_a_goal_never_reached_has_no_rise_time_and_a_small_step_rises_at_once():
    assert math.isnan(goal_metrics(T, 0.1 * np.ones_like(T), 0.0, 40.0, 0.8).rise_time)
    assert goal_metrics(T, 0.78 * np.ones_like(T), 0.0, 40.0, 0.8).rise_time == 0.0


def test_spans_of_a_schedule_and_its_parsing():
    schedule = parse_goals('300:0.5, 360:-0.5,420:nan,480:0.8')
    assert schedule == [(300.0, 0.5), (360.0, -0.5), (420.0, schedule[2][1]), (480.0, 0.8)]
    assert goal_spans(schedule, 600.0) == [(300.0, 360.0, 0.5), (360.0, 420.0, -0.5), (480.0, 600.0, 0.8)]
    t = np.arange(0.0, 600.0, 0.25)
    metrics = schedule_metrics(t, np.zeros_like(t), schedule, 600.0)
    assert [m.h_goal for m in metrics] == [0.5, -0.5, 0.8] and metrics[0].rms == pytest.approx(0.5)
    assert 'goal 0.50 m at 300 s' in metrics[0].line() and 'rise never' in metrics[0].line()
    with pytest.raises(ValueError, match="goal '300': expected T:H"):
        parse_goals('300')
    with pytest.raises(ValueError, match='no height observed'):
        goal_metrics(t, t, 700.0, 800.0, 0.0)


def test_blimp_demo_refuses_a_goal_it_cannot_read(capsys):
    from blimp_learning.apps import cli
    with pytest.raises(SystemExit) as exc:
        cli.main(['demo', '--goals', '300:0.5,360'])
    assert exc.value.code == 2 and "goal '360': expected T:H" in capsys.readouterr().err
