"""Estimation of the position s and speed v on a prior grade map (paper Sec. III).

Pure: floats and numpy arrays in and out, no I/O.

- ``preprocessing``: the low-passes and the measured inclination theta_m (Eq. 3).
- ``ekf``: the paper's EKF, state [s, v] (Eqs. 4-6, 8), optionally with bias, drift rate,
  tire scale and grade-error states.
- ``map_matching``, ``odometry_filter``: map odometry, grade-profile position fixes fused
  with the wheel odometer.
- ``dead_reckoning``: velocity integration, the baseline.
- ``bias``: the paper's accelerometer bias fit (Eq. 8); ``noise``: noise learned from the
  signals.
- ``estimator``: the facade the stack calls (filters behind one interface, modes, counts).
- ``monitor``: the input monitor guarding it (stuck, spikes, stale inputs, fault flags).
"""
