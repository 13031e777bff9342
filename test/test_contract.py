"""The contract's validators over plain (dims, offset, data), without any message class."""
import numpy as np
import pytest

from blimp_learning import contract


def test_command_values_start_at_the_offset_and_need_a_matching_layout():
    assert contract.command_values((), 0, [0.4], 1).tolist() == [0.4]
    assert contract.command_values((('motor', 1, 1),), 2, [7.0, 7.0, -0.2], 1).tolist() == [-0.2]
    with pytest.raises(ValueError, match='expected 1 value'):
        contract.command_values((), 1, [0.4], 1)
    with pytest.raises(ValueError, match='does not describe'):
        contract.command_values((('motor', 2, 2),), 0, [0.4], 1)
    with pytest.raises(ValueError, match='non-finite'):
        contract.command_values((), 0, [np.nan], 1)


def test_fields_round_trip_through_the_validators():
    dims, offset, data = contract.target_fields(12.75, 4, [0.1, -0.2], [0.3])
    t, seq, s, a = contract.target_values(dims, offset, data)
    assert (t, seq, s.tolist(), a.tolist()) == (12.75, 4, [0.1, -0.2], [0.3])
    A, B, f = np.array([[1.0, 0.25], [0.0, 1.0]]), np.array([[0.0], [0.04]]), np.array([0.5, 0.0])
    t, seq, dt, A2, B2, f2 = contract.jacobians_values(*contract.jacobians_fields(1.5, 9, 0.25, A, B, f))
    assert (t, seq, dt) == (1.5, 9, 0.25)
    np.testing.assert_array_equal(np.hstack([A2, B2, f2[:, None]]), np.hstack([A, B, f[:, None]]))


@pytest.mark.parametrize('prefix,reason', [
    ([1.0, 5.0, 3.0], ''), ([-1.0, 0.0, 3.0], 'stamp'), ([1.5, 0.0, 3.0], 'stamp'),
    ([1.0, 1e9, 3.0], 'stamp'), ([1.0, 0.5, 3.0], 'stamp'), ([1.0, 0.0, -2.0], 'model_seq'),
    ([1.0, 0.0, 2.5], 'model_seq'), ([1.0, 0.0, 2.0 ** 53], 'model_seq'),
])
def test_the_vectorised_stamp_check_agrees_with_the_validator(prefix, reason):
    dims, offset, data = contract.target_fields(0.0, 0, [0.0, 0.0], [0.0])
    data[:3] = prefix
    assert bool(contract.valid_stamp_and_seq(np.array([prefix]))[0]) == (reason == '')
    if reason:
        with pytest.raises(ValueError, match=reason):
            contract.target_values(dims, offset, data)
    else:
        assert contract.target_values(dims, offset, data)[1] == 3
