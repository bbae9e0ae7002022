"""``vehicle-stack report RUN.mcap --out PNG``: the run's figure, from the MCAP alone.

Five panels against time: position error of the estimate and of dead reckoning against
the reference unit (``measurement/reference_position``, interpolated at the ``estimate``
times) with the estimate's 2-sigma band; v against v_ref; the force command with its
limits; the grade along the route (against s); cumulative commanded traction energy.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from vehicle_stack.errors import InputError
from vehicle_stack.telemetry.recorder import read_mcap
from vehicle_stack.telemetry.schemas import topic_of


def _nan(x: Any) -> float:
    return float(x) if isinstance(x, int | float) else float("nan")


def load_topics(path: Path) -> dict[str, list[dict[str, Any]]]:
    """topic (without the vehicle prefix) -> payloads in log-time order."""
    if not path.exists():
        raise InputError(f"{path}: no such file")
    by_topic: dict[str, list[tuple[int, dict[str, Any]]]] = defaultdict(list)
    try:
        for m in read_mcap(path):
            by_topic[topic_of(m.topic)].append((m.log_time, m.json()))
    except Exception as exc:  # the reader raises several kinds on a bad file
        raise InputError(f"{path}: not a readable MCAP file: {exc}") from None
    return {k: [p for _, p in sorted(v, key=lambda x: x[0])] for k, v in by_topic.items()}


def _col(rows: list[dict[str, Any]], key: str) -> np.ndarray:
    return np.array([_nan(r.get(key)) for r in rows], dtype=float)


def make_report(path: Path, out: Path) -> dict[str, Any]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    topics = load_topics(path)
    est = topics.get("estimate", [])
    ref_pos = [r for r in topics.get("measurement/reference_position", []) if r.get("valid")]
    refs = topics.get("reference", [])
    cmds = topics.get("command", [])
    if not est and not cmds:
        raise InputError(f"{path}: no estimate or command messages to plot")

    fig, axes = plt.subplots(5, 1, figsize=(11, 14), constrained_layout=True)
    ax_err, ax_v, ax_u, ax_g, ax_e = axes
    fig.suptitle(f"vehicle-stack run: {path.name}")

    # 1. position errors against the reference unit
    t_e = _col(est, "t")
    if est and ref_pos:
        t_r, s_r = _col(ref_pos, "t"), _col(ref_pos, "s_m")
        inside = (t_e >= t_r[0]) & (t_e <= t_r[-1])
        s_true = np.interp(t_e, t_r, s_r)
        err = np.where(inside, _col(est, "s_m") - s_true, np.nan)
        err_dr = np.where(inside, _col(est, "s_dead_reckoning_m") - s_true, np.nan)
        two_sigma = 2.0 * _col(est, "sigma_s_m")
        ax_err.fill_between(t_e, -two_sigma, two_sigma, color="C0", alpha=0.2, label="±2σ")
        ax_err.plot(t_e, err, color="C0", lw=1, label="estimate − reference")
        ax_err.plot(t_e, err_dr, color="C3", lw=1, label="dead reckoning − reference")
        ax_err.legend(loc="upper left")
    else:
        ax_err.text(
            0.5, 0.5, "no reference unit in this run", ha="center", transform=ax_err.transAxes
        )
    ax_err.set_ylabel("position error [m]")
    ax_err.set_title("Position error against the reference unit")

    # 2. speed against the reference speed
    if est:
        ax_v.plot(t_e, _col(est, "v_mps"), lw=1, label="v (estimate)")
    if refs:
        t_ref = _col(refs, "t")
        ax_v.plot(t_ref, _col(refs, "v_ref_mps"), lw=1, label="v_ref")
        ax_v.plot(t_ref, _col(refs, "v_max_mps"), lw=0.6, ls="--", color="grey", label="v_max")
    ax_v.set_ylabel("speed [m/s]")
    ax_v.set_title("Speed and reference")
    ax_v.legend(loc="upper left")

    # 3. force command and its limits
    t_c = _col(cmds, "t")
    u = _col(cmds, "force_n")
    ax_u.plot(t_c, u, lw=0.8, label="force command")
    ax_u.plot(t_c, _col(cmds, "requested_n"), lw=0.5, alpha=0.6, label="MPC request")
    u_min = next((r["force_min_n"] for r in cmds if r.get("force_min_n") is not None), -3000.0)
    u_max = next((r["force_max_n"] for r in cmds if r.get("force_max_n") is not None), 3000.0)
    for lim in (u_min, u_max):
        ax_u.axhline(lim, color="k", ls="--", lw=0.8)
    ax_u.set_ylabel("force [N]")
    ax_u.set_title(f"Force command (limits {u_min:+.0f} / {u_max:+.0f} N)")
    ax_u.legend(loc="upper left")

    # 4. grade along the route
    if refs:
        s_ref = _col(refs, "s_m")
        order = np.argsort(s_ref)
        ax_g.plot(s_ref[order] / 1e3, 100.0 * _col(refs, "grade")[order], lw=1)
    ax_g.set_xlabel("distance along the road [km]")
    ax_g.set_ylabel("grade [%]")
    ax_g.set_title("Road grade along the route (prior map at the estimated position)")

    # 5. cumulative commanded traction energy, sum(max(u, 0) v dt)
    energy = np.zeros(0)
    if cmds:
        v_c = _col(cmds, "v_mps")
        dt = np.diff(t_c, append=t_c[-1])
        power = np.clip(np.nan_to_num(u), 0.0, None) * np.clip(np.nan_to_num(v_c), 0.0, None)
        energy = np.cumsum(power * dt) / 3.6e6
        ax_e.plot(t_c, energy, lw=1)
    ax_e.set_xlabel("time [s]")
    ax_e.set_ylabel("energy [kWh]")
    ax_e.set_title("Cumulative commanded traction energy")
    for ax in (ax_err, ax_v, ax_u, ax_e):
        ax.set_xlabel("time [s]")
        ax.grid(alpha=0.3)
    ax_g.grid(alpha=0.3)

    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return {
        "out": str(out),
        "mcap": str(path),
        "panels": 5,
        "messages": {k: len(v) for k, v in sorted(topics.items())},
        "energy_kwh": float(energy[-1]) if energy.size else 0.0,
    }
