"""Route and plan files: the planner's input ``s_m,v_max_mps[,v_min_mps][,grade]`` (a
:class:`Route`) and its output ``s_m,v_ref_mps,u_N,t_s`` (a :class:`Plan`)."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from vehicle_stack.errors import InputError
from vehicle_stack.io.csvio import TABLE_WORDING, PathLike, read_table, write_columns
from vehicle_stack.planning.reference import Plan
from vehicle_stack.planning.route import Route


def load_route(path: PathLike) -> Route:
    """Read a route; ``v_min_mps`` defaults to ``v_max_mps / 2``, ``grade`` is optional."""
    table = read_table(path, TABLE_WORDING)
    cols = table.select(("s_m", "v_max_mps"), ("v_min_mps", "grade"))
    table.check_increasing(cols["s_m"], "s_m")
    v_max = cols["v_max_mps"]
    v_min = cols.get("v_min_mps", 0.5 * v_max)
    bad = np.flatnonzero((v_max < 0.0) | (v_min < 0.0) | (v_min > v_max))
    if bad.size:  # the line and its values, not only the rule
        i = int(bad[0])
        given = "" if "v_min_mps" in cols else " (v_min_mps defaults to v_max_mps / 2)"
        raise InputError(
            f"{table.at(i)}: need 0 <= v_min_mps <= v_max_mps, got v_min_mps={v_min[i]:g}, "
            f"v_max_mps={v_max[i]:g}{given}"
        )
    try:
        return Route(cols["s_m"], v_max, v_min, cols.get("grade"))
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None


def save_route(path: PathLike, route: Route) -> None:
    cols: dict[str, npt.ArrayLike] = {
        "s_m": route.s_m,
        "v_max_mps": route.v_max_mps,
        "v_min_mps": route.v_min_mps,
    }
    if route.grade is not None:
        cols["grade"] = route.grade
    write_columns(
        path, cols, {"s_m": ".3f", "grade": ".8f", "v_max_mps": ".4f", "v_min_mps": ".4f"}
    )


def load_plan(path: PathLike) -> Plan:
    """Read a plan; ``u_N`` and ``t_s`` default to zeros."""
    table = read_table(path, TABLE_WORDING)
    cols = table.select(("s_m", "v_ref_mps"), ("u_n", "t_s"))
    table.check_increasing(cols["s_m"], "s_m")
    n = cols["s_m"].size
    return Plan(
        cols["s_m"],
        cols["v_ref_mps"],
        cols.get("u_n", np.zeros(n)),
        cols.get("t_s", np.zeros(n)),
    )


def save_plan(path: PathLike, plan: Plan) -> None:
    write_columns(
        path,
        {"s_m": plan.s_m, "v_ref_mps": plan.v_ref_mps, "u_N": plan.u_n, "t_s": plan.t_s},
        {"s_m": ".3f", "v_ref_mps": ".5f", "u_N": ".2f", "t_s": ".4f"},
    )
