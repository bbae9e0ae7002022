"""``vehicle-stack report RUN.mcap --out PNG``: the run's figure, from the MCAP alone.

Five panels against time: position error of the estimate and of dead reckoning against
the reference unit (``measurement/reference_position``, interpolated at the ``estimate``
times) with the estimate's 2-sigma band; v against v_ref; the force command with its
limits; the grade along the route (against s); cumulative commanded traction energy.

The title names the drive (the log's file name and the profile: from the caller, else from
the ``summary.json`` that ``demo`` writes beside the MCAP), not the MCAP. A replay is open
loop (its health messages have no bus): a caption line says so, since the commands then
change nothing in the speed, which is the log's (a command held at its limit while the
vehicle stands is the controller asking, not the vehicle refusing). Legends sit right of
the panels, outside the data.
"""

from __future__ import annotations

import json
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


OPEN_LOOP_CAPTION = (
    "open loop: commands are computed, not applied; the vehicle's speed is the log's"
)


def drive_of(path: Path) -> str | None:
    """``LOG, profile P`` from the ``summary.json`` beside the MCAP (``demo`` writes it),
    or None."""
    summary = path.with_name("summary.json")
    try:
        result = json.loads(summary.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(result, dict) or not isinstance(result.get("log"), str):
        return None
    profile = result.get("profile")
    return f"{Path(result['log']).name}, profile {profile}" if profile else Path(result["log"]).name


def is_open_loop(topics: dict[str, list[dict[str, Any]]]) -> bool:
    """A replay: its health messages carry no bus (live runs have one)."""
    health = topics.get("health", [])
    return bool(health) and all(h.get("bus") is None for h in health)


def _legend_outside(ax: Any) -> None:
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=9)


def make_report(
    path: Path, out: Path, drive: str | None = None, open_loop: bool | None = None
) -> dict[str, Any]:
    """The figure of the run in ``path``; ``drive`` names it in the title (default:
    :func:`drive_of`), ``open_loop`` adds the caption (default: :func:`is_open_loop`)."""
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

    drive = drive or drive_of(path) or f"drive not named (recording {path.name})"
    open_loop = is_open_loop(topics) if open_loop is None else open_loop
    fig, axes = plt.subplots(5, 1, figsize=(12, 14.5), constrained_layout=True)
    ax_err, ax_v, ax_u, ax_g, ax_e = axes
    kind = "replay" if open_loop else "run"
    title = f"{drive}: {kind}"
    if open_loop:
        title += f"\n{OPEN_LOOP_CAPTION}"
    fig.suptitle(title, fontsize=12)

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
        _legend_outside(ax_err)
    else:
        ax_err.text(
            0.5, 0.5, "no reference unit in this run", ha="center", transform=ax_err.transAxes
        )
    ax_err.set_ylabel("position error [m]")
    ax_err.set_title("Position error against the reference unit")

    # 2. speed against the reference speed
    if est:
        v_label = "v (estimate, from the log)" if open_loop else "v (estimate)"
        ax_v.plot(t_e, _col(est, "v_mps"), lw=1, label=v_label)
    if refs:
        t_ref = _col(refs, "t")
        ax_v.plot(t_ref, _col(refs, "v_ref_mps"), lw=1, label="v_ref")
        ax_v.plot(t_ref, _col(refs, "v_max_mps"), lw=0.6, ls="--", color="grey", label="v_max")
    ax_v.set_ylabel("speed [m/s]")
    ax_v.set_title("Speed and reference")
    _legend_outside(ax_v)

    # 3. force command and its limits
    t_c = _col(cmds, "t")
    u = _col(cmds, "force_n")
    # the command (after the safety gate) wide and light underneath, the MPC's request thin
    # and dashed on top: where they differ, the gate clamped or rate-limited the request
    ax_u.plot(t_c, u, lw=2.2, alpha=0.45, color="C0", zorder=2, label="force command (sent)")
    ax_u.plot(
        t_c,
        _col(cmds, "requested_n"),
        lw=0.7,
        ls=(0, (3, 1.5)),
        color="C1",
        zorder=3,
        label="MPC request",
    )
    u_min = next((r["force_min_n"] for r in cmds if r.get("force_min_n") is not None), -3000.0)
    u_max = next((r["force_max_n"] for r in cmds if r.get("force_max_n") is not None), 3000.0)
    for lim in (u_min, u_max):
        ax_u.axhline(lim, color="k", ls="--", lw=0.8)
    if open_loop and cmds:  # where the log stands while the plan asks to drive
        standing = (np.nan_to_num(_col(cmds, "v_mps")) < 0.5) & (
            np.nan_to_num(_col(cmds, "v_ref_mps")) > 1.0
        )
        if standing.any():
            ax_u.fill_between(
                t_c,
                0.0,
                1.0,
                where=standing,
                transform=ax_u.get_xaxis_transform(),
                color="C7",
                alpha=0.2,
                lw=0.0,
                label="log stands, v_ref > 0\n(open loop: the command\ncannot move it)",
            )
    ax_u.set_ylabel("force [N]")
    ax_u.set_title(f"Force command (limits {u_min:+.0f} / {u_max:+.0f} N)")
    _legend_outside(ax_u)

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
        "drive": drive,
        "open_loop": open_loop,
        "messages": {k: len(v) for k, v in sorted(topics.items())},
        "energy_kwh": float(energy[-1]) if energy.size else 0.0,
    }
