"""The one RMSE the experiments, demo and eval report."""
import numpy as np

from blimp_learning.evaluation.metrics import rms_error


def test_rms_error_is_per_output():
    predicted = np.array([[0.0, 1.0], [2.0, 1.0]])
    truth = np.array([[1.0, 1.0], [0.0, 4.0]])
    np.testing.assert_allclose(rms_error(predicted, truth), [np.sqrt(2.5), np.sqrt(4.5)])


def test_rms_error_of_an_empty_set_is_nan_for_every_output():
    assert np.isnan(rms_error(np.zeros((0, 3)), np.zeros((0, 3)))).all()
    assert rms_error(np.zeros((0, 3)), np.zeros((0, 3))).shape == (3,)
