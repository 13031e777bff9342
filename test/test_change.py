"""The change detector (blimp_learning.online.change) on synthetic standardised errors; no ROS."""
import numpy as np
import pytest

from blimp_learning.online.change import BLOCK, WARMUP_BLOCKS, ChangeDetector, cusum_arl


def alarms(detector: ChangeDetector, Z) -> list:
    """Transitions seen at each alarm, feeding Z one block at a time."""
    out = []
    for start in range(0, len(Z), detector.block):
        if detector.update(Z[start:start + detector.block]):
            out.append(detector.seen)
    return out


def test_a_mean_shift_is_detected_on_its_side_and_its_onset_found():
    rng = np.random.default_rng(0)
    change = 40 * BLOCK                                 # well after the warm-up
    Z = rng.standard_normal((change + 20 * BLOCK, 2))
    Z[change:, 1] -= 0.5                                # ~2.2 block standard deviations, output 2
    d = ChangeDetector(2, threshold=6.0)
    found = alarms(d, Z)
    assert found and change < found[0] <= change + 8 * BLOCK
    again = ChangeDetector(2, threshold=6.0)
    assert alarms(again, Z[:found[0]]) == found[:1]
    assert again.statistic == 0.0                       # the sums restarted
    assert abs(again.onset - change) <= 5 * BLOCK      # noise before it can start the sum early


def test_no_alarm_on_calibrated_noise_and_none_before_the_warm_up():
    rng = np.random.default_rng(1)
    d = ChangeDetector(2, threshold=6.0)
    assert alarms(d, rng.standard_normal((400 * BLOCK, 2))) == []   # ~1.6 h at 4 Hz
    early = ChangeDetector(1, threshold=0.1)
    Z = 5.0 + rng.standard_normal((WARMUP_BLOCKS * BLOCK, 1))       # anything before it is armed
    assert alarms(early, Z) == [] and early.statistic == 0.0


def test_false_alarm_rate_matches_an_independent_simulation_and_siegmunds_formula():
    # Block size 1 and a long scale memory make the detector's input i.i.d. N(0, 1) samples with
    # an almost exact scale: its mean run length must match a CUSUM written out here, simulated
    # over many runs at once, and Siegmund's approximation.
    h, k = 3.0, 0.5
    rng = np.random.default_rng(2)
    n, warmup = 20_000, 1000
    d = ChangeDetector(1, threshold=h, reference=k, block=1, scale_blocks=n, warmup_blocks=warmup,
                       holdoff_blocks=0)
    found = alarms(d, rng.standard_normal((n, 1)))
    detector_arl = (n - warmup) / len(found)               # ~320 alarms: a 6 % standard error

    runs, steps = 4000, 400
    x = rng.standard_normal((steps, runs))
    up, low = np.zeros(runs), np.zeros(runs)
    first = np.full(runs, steps)
    for t in range(steps):
        up, low = np.maximum(0, up + x[t] - k), np.maximum(0, low - x[t] - k)
        hit = ((up > h) | (low > h)) & (first == steps)
        first[hit] = t + 1
    assert np.mean(first == steps) < 0.01                       # nearly every run alarmed
    simulated_arl = first.mean()
    two_sided = cusum_arl(0.0, h, k) / 2                        # two equal, nearly exclusive sides
    assert detector_arl == pytest.approx(simulated_arl, rel=0.15)
    assert simulated_arl == pytest.approx(two_sided, rel=0.15)


def test_siegmunds_formula_against_the_published_run_lengths():
    # The tabulated one-sided CUSUM run lengths for k = 0.5 (Montgomery, Introduction to
    # Statistical Quality Control, table of the tabular CUSUM's ARL): h = 4: 336 in control,
    # 8.38 at a one-sigma shift; h = 5: 930 and 10.4.
    assert cusum_arl(0.0, 4.0, 0.5) == pytest.approx(336, rel=0.02)
    assert cusum_arl(1.0, 4.0, 0.5) == pytest.approx(8.38, rel=0.02)
    assert cusum_arl(0.0, 5.0, 0.5) == pytest.approx(930, rel=0.02)
    assert cusum_arl(1.0, 5.0, 0.5) == pytest.approx(10.4, rel=0.02)
    assert cusum_arl(0.5, 4.0, 0.5) == pytest.approx((4.0 + 1.166) ** 2)   # Δ = 0: the b² limit


def test_a_constant_bias_or_a_wrong_scale_of_the_errors_changes_nothing():
    # The model over-confident by a factor of 3, or biased by a constant: the same alarms.
    rng = np.random.default_rng(3)
    Z = rng.standard_normal((200 * BLOCK, 2))
    Z[120 * BLOCK:, 0] += 0.6
    reference = alarms(ChangeDetector(2, threshold=5.0), Z)
    assert reference
    assert alarms(ChangeDetector(2, threshold=5.0), 3.0 * Z) == reference
    assert alarms(ChangeDetector(2, threshold=5.0), Z + np.array([0.4, -0.2])) == reference


def test_saved_state_resumes_the_test_where_it_was():
    rng = np.random.default_rng(4)
    Z = rng.standard_normal((300 * BLOCK + 7, 2))
    Z[200 * BLOCK:, 1] += 0.5
    whole = ChangeDetector(2, threshold=8.0)
    first = alarms(whole, Z[:150 * BLOCK + 7])
    resumed = ChangeDetector(2, threshold=8.0)
    resumed.load_state({k: v.copy() for k, v in whole.state().items()})
    later = alarms(whole, Z[150 * BLOCK + 7:])
    assert first == [] and later and alarms(resumed, Z[150 * BLOCK + 7:]) == later
    with pytest.raises(ValueError, match='state for 2 outputs, expected 3'):
        ChangeDetector(3, threshold=5.0).load_state(whole.state())


def test_bad_input_is_refused_or_skipped():
    with pytest.raises(ValueError, match='threshold must be positive'):
        ChangeDetector(2, threshold=0.0)
    d = ChangeDetector(2, threshold=5.0)
    with pytest.raises(ValueError, match='z rows must have 2 values'):
        d.update(np.zeros((1, 3)))
    d.update(np.array([[np.nan, 0.0], [np.inf, 1.0], [0.1, 0.2]]))
    assert d.seen == 1 and d.skipped == 2
    state = d.state()
    del state['variance']
    with pytest.raises(ValueError, match='change detector state without variance'):
        ChangeDetector(2, threshold=5.0).load_state(state)
