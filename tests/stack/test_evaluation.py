"""The evaluation against the reference unit on its own (``stack/evaluation.py``)."""

from __future__ import annotations

import math

import pytest

from vehicle_stack.config import EstimatorConfig
from vehicle_stack.estimation.estimator import Estimator
from vehicle_stack.messages import ReferencePosition
from vehicle_stack.stack.evaluation import PositionErrors, add_reference


def test_running_summary_rmse_final_max_and_two_sigma() -> None:
    errors = PositionErrors()
    assert errors.summary() == {}
    for e, var in [(1.0, 1.0), (-3.0, 1.0), (2.0, math.nan)]:
        errors.add(e, var)
    assert errors.summary() == {
        "rmse_m": pytest.approx(math.sqrt(14.0 / 3.0)),
        "final_error_m": 2.0,
        "max_error_m": 3.0,
        "within_2sigma": 0.5,  # of the two with a variance, |1| <= 2, |-3| > 2
    }
    assert list(errors.errors) == [1.0, -3.0, 2.0]
    no_sigma = PositionErrors()
    no_sigma.add(-0.5)
    assert no_sigma.summary() == {"rmse_m": 0.5, "final_error_m": 0.5, "max_error_m": 0.5}


def test_a_bounded_history_keeps_the_last_samples_and_the_same_summary() -> None:
    full, bounded = PositionErrors(), PositionErrors(history=3)
    for k in range(10):
        for errors in (full, bounded):
            errors.add(0.1 * k - 0.4, 0.04)
    assert list(bounded.errors) == list(full.errors)[-3:]
    assert bounded.summary() == full.summary()


def test_reference_frames_count_once_dead_reckoning_has_a_speed() -> None:
    est = Estimator(EstimatorConfig(kind="dead_reckoning"), None, 100.0, 50.0)
    dr, ekf = PositionErrors(), PositionErrors()
    add_reference(est, ReferencePosition(0.0, 0.0, 0.0), dr, ekf)
    assert dr.summary() == {}  # no wheel speed yet
    est.on_wheel_speed(0.0, 10.0)
    est.on_wheel_speed(0.02, 10.0)
    add_reference(est, ReferencePosition(0.1, 5.0, 10.0, valid=False), dr, ekf)
    assert dr.summary() == {}  # an invalid reference is no sample
    add_reference(est, ReferencePosition(0.1, 0.5, 10.0), dr, ekf)
    assert list(dr.errors) == [pytest.approx(est.dead_reckoning.position_at(0.1) - 0.5)]
    assert ekf.summary() == {}  # no map: dead reckoning only
