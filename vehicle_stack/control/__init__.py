"""Control (paper: Low-Level Controller): pure functions and small classes, no I/O.

- ``mpc``: the OSQP MPC tracking v_ref with grade preview (paper Eq. 14).
- ``safety``: the safety gate: force limits, rate limit, stale-input fallback (modes).
"""
