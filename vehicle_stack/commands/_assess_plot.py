"""The figure of ``map assess``: one look tells where a GPS loss is covered by the map.

Two panels against the position along the route (km): the route's grade, and the bound on
the position's sigma after the chosen outage when the GPS is lost there (with the map's
stated error, with an exact map, and velocity integration's), on a log scale. The
stretches to avoid (the map removes less than a fifth of velocity integration's sigma)
are shaded red on both. matplotlib is imported here, when the figure is drawn.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from vehicle_stack.estimation.assess import NO_HELP_RATIO, Assessment


def plot_assessment(path: Path, a: Assessment, s_m: Any, grade: Any, title: str) -> None:
    """Write the PNG of ``a`` (the route's grade ``s_m``, ``grade``) to ``path``."""
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    k = int(np.searchsorted(a.lengths_m, a.outage_m))
    km_out = a.outage_m / 1000.0
    x = np.array([st.s_m for st in a.stretches]) / 1000.0
    sig = np.array([st.sigma_m[k] for st in a.stretches])
    sig_exact = np.array([st.sigma_exact_map_m[k] for st in a.stretches])
    avoid = [st.s_m for st in a.stretches if st.avoid]
    width = (a.stretches[1].s_m - a.stretches[0].s_m) / 1000.0 if len(a.stretches) > 1 else 0.1

    fig = Figure(figsize=(12, 6.5), layout="constrained")
    FigureCanvasAgg(fig)
    fig.suptitle(f"{title}: position sigma after {km_out:g} km of GPS loss", fontsize=12)
    ax_g, ax_s = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [1, 2]})
    ax_g.plot(np.asarray(s_m) / 1000.0, 100.0 * np.asarray(grade), color="k", lw=0.9)
    ax_g.axhline(0.0, color="0.7", lw=0.6)
    ax_g.set_ylabel("grade [%]")
    ax_g.set_title("the route's grade", fontsize=10)
    ax_s.step(x, sig, where="post", color="tab:blue", lw=1.2, label="bound, map as stated")
    ax_s.step(x, sig_exact, where="post", color="tab:green", lw=0.9, ls="--", label="exact map")
    vi = float(a.sigma_vi_m[k])
    ax_s.axhline(vi, color="tab:red", lw=1.0, ls=":", label="velocity integration")
    ax_s.axhline(
        NO_HELP_RATIO * vi,
        color="tab:red",
        lw=0.6,
        alpha=0.5,
        label=f"{NO_HELP_RATIO:g}x: avoid above",
    )
    ax_s.set_yscale("log")
    ax_s.set_xlabel("position where the GPS is lost [km]")
    ax_s.set_ylabel(f"sigma after {km_out:g} km [m]")
    ax_s.set_title(
        f"the best any estimator can do (PCRLB), {a.speed_mps * 3.6:.0f} km/h; red: avoid, "
        f"the map removes < {100 * (1 - NO_HELP_RATIO):.0f} % of velocity integration's sigma",
        fontsize=10,
    )
    for ax in (ax_g, ax_s):
        for s0 in avoid:
            ax.axvspan(s0 / 1000.0, s0 / 1000.0 + width, color="tab:red", alpha=0.15, lw=0)
        ax.grid(alpha=0.3)
    ax_s.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=9)
    fig.savefig(path, dpi=100)
