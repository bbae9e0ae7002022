"""What a plan is made from: a route (a CSV, or the name of a bundled route) and the grade
map it is planned on (a map CSV, or the route's own grade column)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from vehicle_stack.errors import InputError
from vehicle_stack.io.map_files import load_grade_map
from vehicle_stack.io.route_files import load_route
from vehicle_stack.maps.grade_map import GradeMap
from vehicle_stack.planning.route import Route

ROUTES_DIR = Path(__file__).resolve().parents[1] / "data" / "routes"
DEFAULT_ROUTE = "urban-12km"


def bundled_routes() -> dict[str, Path]:
    """Bundled route name (file stem with '-' for '_') to its CSV."""
    return {p.stem.replace("_", "-"): p for p in sorted(ROUTES_DIR.glob("*.csv"))}


def resolve_route(name_or_path: str) -> Path:
    """A route CSV path, or the name of a bundled route (``urban-12km``)."""
    path = Path(name_or_path)
    if path.exists() or path.suffix.lower() == ".csv" or "/" in name_or_path:
        return path
    routes = bundled_routes()
    key = name_or_path.replace("_", "-")
    if key in routes:
        return routes[key]
    raise InputError(
        f"{name_or_path}: no such route file or bundled route (bundled: {', '.join(routes)})"
    )


@dataclass(frozen=True)
class PlanInputs:
    route: Route
    grade_map: GradeMap | None
    route_path: Path
    map_path: Path | None


def load_inputs(route: str, map_path: str | None = None) -> PlanInputs:
    """Read the route (file or bundled name) and the optional grade map."""
    rpath = resolve_route(route)
    r = load_route(rpath)
    gm = None
    mpath = Path(map_path) if map_path else None
    if mpath is not None:
        gm = load_grade_map(mpath)
        if r.s_m[0] < gm.s_min - 1.0 or r.s_m[-1] > gm.s_max + 1.0:
            raise InputError(
                f"{mpath}: the map covers s = {gm.s_min:.1f}..{gm.s_max:.1f} m, the route "
                f"{rpath} spans {r.s_m[0]:.1f}..{r.s_m[-1]:.1f} m"
            )
    elif r.grade is None:
        raise InputError(f"{rpath}: the route has no grade column; give the grade with --map")
    return PlanInputs(r, gm, rpath, mpath)
