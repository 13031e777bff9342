"""Transition pairing: zero-order hold, and every rejection reason counted."""
import numpy as np
import pytest

from blimp_learning.online.transitions import TransitionPairer

LO, HI = [-1.0, -0.6, -1.0], [1.0, 0.6, 1.0]


def make():
    return TransitionPairer(dt=0.25, dt_tolerance=0.2, x_lo=LO, x_hi=HI)


def test_pairs_states_with_the_held_command():
    p = make()
    p.on_command([0.3])
    assert p.on_state(0.0, [0.0, 0.0]) is None
    tr = p.on_state(0.25, [0.01, 0.05])
    assert tr.t == 0.0 and tr.a[0] == 0.3
    np.testing.assert_array_equal(tr.x, [0.0, 0.0, 0.3])
    np.testing.assert_array_equal(tr.s_next, [0.01, 0.05])
    p.on_command([-0.2])
    tr2 = p.on_state(0.5, [0.02, 0.0])
    np.testing.assert_array_equal(tr2.s, tr.s_next)
    assert tr2.a[0] == -0.2
    assert p.accepted == 2 and sum(p.rejected.values()) == 0


def test_time_backwards_resets_and_no_transition_spans_it():
    p = make()
    p.on_command([0.0])
    p.on_state(10.0, [0.0, 0.0])
    assert p.on_state(10.25, [0.0, 0.0]) is not None
    assert p.on_state(0.0, [0.5, 0.0]) is None          # sim restart
    assert p.rejected['time_backwards'] == 1
    tr = p.on_state(0.25, [0.5, 0.1])
    np.testing.assert_array_equal(tr.s, [0.5, 0.0])     # pairs with the post-restart state


def test_gap_is_rejected_then_pairing_resumes():
    p = make()
    p.on_command([0.0])
    p.on_state(0.0, [0.0, 0.0])
    assert p.on_state(5.0, [0.1, 0.0]) is None
    assert p.rejected['period'] == 1
    assert p.on_state(5.25, [0.1, 0.0]) is not None


@pytest.mark.parametrize('s,reason', [([np.nan, 0.0], 'non_finite'), ([0.0, 0.0, 0.0], 'non_finite'),
                                      ([2.0, 0.0], 'outside_box')])
def test_bad_states_are_counted(s, reason):
    p = make()
    p.on_command([0.0])
    p.on_state(0.0, [0.0, 0.0])
    assert p.on_state(0.25, s) is None
    assert p.rejected[reason] == 1


def test_bad_commands_keep_the_previous_one():
    p = make()
    p.on_command([0.4])
    assert not p.on_command([np.inf])
    assert not p.on_command([0.1, 0.2])
    assert p.rejected['bad_command'] == 2
    p.on_state(0.0, [0.0, 0.0])
    assert p.on_state(0.25, [0.0, 0.0]).a[0] == 0.4


def test_no_command_yet_is_counted():
    p = make()
    p.on_state(0.0, [0.0, 0.0])
    assert p.on_state(0.25, [0.0, 0.0]) is None
    assert p.rejected['no_command'] == 1


def test_bad_box_is_an_error():
    with pytest.raises(ValueError, match='box'):
        TransitionPairer(0.25, 0.2, [1.0, 0.0, 0.0], [0.0, 1.0, 1.0])


def test_a_prev_is_the_command_of_the_clean_period_before():
    p = make()
    p.on_command([0.3])
    p.on_state(0.0, [0.0, 0.0])
    first = p.on_state(0.25, [0.0, 0.0])
    assert first.a_prev is None                         # nothing before the first period
    p.on_command([-0.2])
    second = p.on_state(0.5, [0.0, 0.0])
    assert second.a_prev[0] == 0.3 and second.a[0] == -0.2
    p.on_command([0.5])
    assert p.on_state(0.75, [2.0, 0.0]) is None         # outside the box: its command is still known
    p.on_command([0.1])
    assert p.on_state(1.0, [0.0, 0.0]) is None          # starts outside the box
    p.on_command([0.7])
    assert p.on_state(1.25, [0.0, 0.0]).a_prev[0] == 0.1


@pytest.mark.parametrize('interrupt', ['gap', 'reset', 'non_finite', 'time_backwards'])
def test_no_a_prev_is_made_up_across_an_interruption(interrupt):
    p = make()
    p.on_command([0.3])
    p.on_state(0.0, [0.0, 0.0])
    p.on_state(0.25, [0.0, 0.0])
    t = 0.5
    if interrupt == 'gap':
        p.on_state(5.0, [0.0, 0.0])
        t = 5.25
    elif interrupt == 'reset':
        p.reset()
        p.on_state(0.5, [0.0, 0.0])
        t = 0.75
    elif interrupt == 'non_finite':
        p.on_state(0.5, [np.nan, 0.0])
        p.on_state(0.75, [0.0, 0.0])
        t = 1.0
    else:
        p.on_state(0.1, [0.0, 0.0])
        t = 0.35
    p.on_command([-0.4])
    tr = p.on_state(t, [0.0, 0.0])
    assert tr is not None and tr.a[0] == -0.4 and tr.a_prev is None
    p.on_command([0.2])
    assert p.on_state(t + 0.25, [0.0, 0.0]).a_prev[0] == -0.4   # known again after one clean period


def test_a_period_that_touched_a_wall_is_refused_and_a_late_contact_counted():
    p = TransitionPairer(0.25, 0.2, [-1, -1, -1], [1, 1, 1])
    p.on_state(0.0, [0.0, 0.0])
    p.on_command([0.5])
    p.on_contact(0.25)                       # the contact of the period ending at 0.25 s comes first
    assert p.on_state(0.25, [0.1, 0.0]) is None and p.rejected['wall_contact'] == 1
    assert p.on_state(0.5, [0.1, 0.0]) is not None and p.accepted == 1
    assert p.on_contact(0.5)                 # heard after its state: the caller takes it back
    assert p.rejected['wall_contact'] == 2 and p.accepted == 0
    assert p.on_state(0.75, [0.1, 0.0]) is not None
    assert not p.on_contact(0.5) and p.rejected['late_contact'] == 1   # older: too late
