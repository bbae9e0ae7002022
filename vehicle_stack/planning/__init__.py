"""Planning (paper: High-Level Planner): pure, arrays in and out, no I/O.

- ``route``: the route, its traffic-speed bounds v_min(s), v_max(s) and grade.
- ``dp``: the paper's dynamic programming for the energy-optimal v_ref(s) (Eqs. 11-13).
- ``reference``: v_ref(s) and the MPC's preview over its horizon.
- ``optimum``: the DP against its converged optimum (refinement, equal trip time).
"""
