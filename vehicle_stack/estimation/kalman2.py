"""A two-state Kalman filter's covariance algebra in plain floats (the paper's EKF, [s, v]).

numpy costs about 1 us a call whatever the size, and one predict + update of a 2x2
filter makes a dozen calls (``F @ P @ F.T``, ``np.outer``, ``np.eye``...) for a few dozen
flops: written out in Python floats the same algebra is several times faster
(docs/benchmarks.md). filterpy and numpy have no such scalar path, hence this module.
The formulas are the same as the numpy filter's (no symmetrization, the Joseph form),
so the results agree to rounding (about 1e-15), not bit for bit: numpy's matrix
products round differently (fused multiply-adds). Pure: tuples in, tuples out.

A 2x2 matrix is the sequence (m00, m01, m10, m11), row-major (``P.ravel().tolist()``); a
vector the sequence (v0, v1). The results are tuples.
"""

from __future__ import annotations

from collections.abc import Sequence

Mat2 = tuple[float, float, float, float]
Vec2 = tuple[float, float]


def propagate(P: Sequence[float], F: Sequence[float], Q: Sequence[float]) -> Mat2:
    """F P F^T + Q."""
    p00, p01, p10, p11 = P
    f00, f01, f10, f11 = F
    m00 = f00 * p00 + f01 * p10
    m01 = f00 * p01 + f01 * p11
    m10 = f10 * p00 + f11 * p10
    m11 = f10 * p01 + f11 * p11
    return (
        m00 * f00 + m01 * f01 + Q[0],
        m00 * f10 + m01 * f11 + Q[1],
        m10 * f00 + m11 * f01 + Q[2],
        m10 * f10 + m11 * f11 + Q[3],
    )


def innovation_variance(P: Sequence[float], H: Sequence[float], r: float) -> tuple[Vec2, float]:
    """P H^T and the innovation variance H P H^T + r of a scalar measurement z = H x."""
    p00, p01, p10, p11 = P
    h0, h1 = H
    a0 = p00 * h0 + p01 * h1
    a1 = p10 * h0 + p11 * h1
    return (a0, a1), h0 * a0 + h1 * a1 + r


def joseph_update(P: Sequence[float], K: Sequence[float], H: Sequence[float], r: float) -> Mat2:
    """(I - K H) P (I - K H)^T + r K K^T: the updated covariance with the gain K."""
    p00, p01, p10, p11 = P
    k0, k1 = K
    h0, h1 = H
    i00, i01 = 1.0 - k0 * h0, -k0 * h1
    i10, i11 = -k1 * h0, 1.0 - k1 * h1
    m00 = i00 * p00 + i01 * p10
    m01 = i00 * p01 + i01 * p11
    m10 = i10 * p00 + i11 * p10
    m11 = i10 * p01 + i11 * p11
    rk0, rk1 = r * k0, r * k1
    return (
        m00 * i00 + m01 * i01 + rk0 * k0,
        m00 * i10 + m01 * i11 + rk0 * k1,
        m10 * i00 + m11 * i01 + rk1 * k0,
        m10 * i10 + m11 * i11 + rk1 * k1,
    )
