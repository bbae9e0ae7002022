"""The estimator settings the experiments share."""

from __future__ import annotations

from vehicle_stack.estimation.estimator_config import EstimatorConfig
from vehicle_stack.estimation.map_matching import MatchConfig

#: map odometry told the map is exact: no grade error of the map (``map_grade_std = 0``;
#: the default assumes 2 m RMSE elevation data) and the long hills' tilt kept
#: (``detrend = false``; the default removes it, as suits a map from elevation data)
EXACT_MAP = EstimatorConfig(matching=MatchConfig(map_grade_std=0.0, detrend=False))
#: the paper's EKF: [s, v] with theta_m, no matching
PAPER_EKF = EstimatorConfig(kind="ekf", map_matching=False)
