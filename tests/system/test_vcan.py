"""The stack live on a real kernel vcan0, with can-utils as the outside peers.

Where this machine's kernel has CAN (``/sys/class/net/vcan0`` or the modules load), the
test runs directly; otherwise it runs inside scripts/vcan_vm.sh (Debian's kernel under
QEMU). In there: ``cansend`` injects an error frame (controller: rx error-passive),
``canplayer`` plays the first 20 s of the bundled paper-sim drive into vcan0, then
``ip link set vcan0 down`` for 3 s and ``up`` again, and ``canplayer`` plays the next 20 s;
``vehicle-stack run --interface socketcan --channel vcan0`` drives on it, writing its
health to a JSON-lines file and a summary on exit, and ``candump -L`` records the bus
(the inputs with the kernel rx timestamps the stack saw, and what the stack sent). Every
command frame must decode with a valid counter and checksum, the forces before the
outage must match replay mode's on the same frames, nothing may go out while vcan0 is
down, the health must say so, and control must come back after. One VM boot for all.
"""

from __future__ import annotations

import itertools
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import can
import numpy as np
import pytest

from vehicle_stack.can.bus import BusMonitor
from vehicle_stack.can.codec import Codec
from vehicle_stack.can.profile import load_profile
from vehicle_stack.config import Config
from vehicle_stack.io.logs import read_log, write_log
from vehicle_stack.messages import CommandMode
from vehicle_stack.stack.replay import resolve_inputs, run_replay

ROOT = Path(__file__).resolve().parents[2]
REPLAY = ROOT / "replay"
PART_S = 20.0  # each half of the drive
DOWN_S = 3.0  # vcan0 down this long between the halves
CMD_ID = 0x200

pytestmark = [pytest.mark.vcan, pytest.mark.slow]  # one VM boot: ~2.5 min

INNER = r"""
set -u
export PATH=$PATH:/usr/sbin:/sbin
out={out}
now() {{ date +%s.%N; }}
# until the stack has caught up: its health counts $1 frames (under TCG it handles fewer
# frames a second than the bus carries, and the rest wait in its socket)
settle() {{
    for i in $(seq 1 600); do
        cur=$(tail -n 1 $out/health.jsonl 2>/dev/null | grep -o '"frames":[0-9]*' | cut -d: -f2)
        [ "${{cur:-0}}" -ge "$1" ] && return
        sleep 1
    done
}}
# a socket buffer for ~2 min of this bus: under TCG the stack can fall behind, and with the
# default ~200 kB the kernel drops what does not fit (the stack then sees counter gaps)
echo 16777216 > /proc/sys/net/core/rmem_max
echo 16777216 > /proc/sys/net/core/rmem_default
# Zenoh off (the health log stays): with it on, the stack under TCG fell seconds behind
# the bus; the Zenoh path is tested on the host (tests/telemetry/)
printf '[telemetry]\nenabled = false\n' > $out/stack.toml
candump -D -L vcan0 > $out/bus.log 2>$out/candump.err &
dump=$!
PYTHONDONTWRITEBYTECODE=1 {python} -m vehicle_stack run --interface socketcan --channel vcan0 \
    --map {map} --route {route} --config $out/stack.toml --health-log $out/health.jsonl \
    --json > $out/run.json 2> $out/run.err &
stack=$!
for i in $(seq 1 1200); do
    grep -q "running on socketcan:vcan0" $out/run.err && break; sleep 0.5
done
cansend vcan0 20000004#0010000000000000
canplayer -I {part1} vcan0=vcan0
settle {n1}
now > $out/predown_t
ip link set vcan0 down
now > $out/down_t
sleep {down_s}
now > $out/up_t
ip link set vcan0 up
canplayer -I {part2} vcan0=vcan0
settle {n2}
kill -INT $stack; wait $stack; echo "stack rc $?" > $out/stack.rc
now > $out/end_t
sleep 0.5; kill $dump
"""


def _host_has_vcan() -> bool:
    return Path("/sys/class/net/vcan0").exists()


def _tools_missing() -> list[str]:
    need = ["candump", "canplayer"]
    if not _host_has_vcan():
        need += ["qemu-system-x86_64", "busybox", "cpio"]
    return [t for t in need if shutil.which(t) is None]


@pytest.fixture(scope="module")
def live_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    missing = _tools_missing()
    if missing:
        pytest.skip(f"missing {', '.join(missing)} (scripts/bootstrap.sh --test installs them)")
    out = tmp_path_factory.mktemp("vcan")
    frames = list(read_log(REPLAY / "paper-sim.log"))
    t0 = frames[0].timestamp
    parts = [out / "part1.log", out / "part2.log"]
    halves = [
        [f for f in frames if f.timestamp - t0 < PART_S],
        [f for f in frames if PART_S <= f.timestamp - t0 < 2 * PART_S],
    ]
    for path, half in zip(parts, halves, strict=True):
        write_log(path, half)
    inner = INNER.format(
        out=out,
        python=sys.executable,
        part1=parts[0],
        part2=parts[1],
        down_s=DOWN_S,
        n1=1 + len(halves[0]),  # the error frame, the first half
        n2=1 + len(halves[0]) + len(halves[1]),
        map=REPLAY / "paper-sim.map.csv",
        route=REPLAY / "paper-sim.route.csv",
    )
    if _host_has_vcan():
        subprocess.run(["sh", "-c", inner], check=True, timeout=600, cwd=ROOT)
    else:
        proc = subprocess.run(
            [str(ROOT / "scripts" / "vcan_vm.sh"), str(out), inner],
            capture_output=True,
            text=True,
            timeout=1200,
            check=False,
        )
        assert proc.returncode == 0, (proc.stderr, (out / "console.log").read_text())
    return out


def _time(run: Path, name: str) -> float:
    return float((run / name).read_text())


STACK_IDS = (CMD_ID, 0x300)  # the stack's command and status


def _bus(run: Path, stack: bool) -> list[can.Message]:
    """candump's record: the stack's frames, or the inputs (everything else)."""
    frames = can.LogReader(str(run / "bus.log"))
    return [f for f in frames if (f.arbitration_id in STACK_IDS) == stack]


def _commands(frames: list[can.Message]) -> list[can.Message]:
    return [f for f in frames if f.arbitration_id == CMD_ID]


def _health(run: Path) -> list[dict]:
    lines = (run / "health.jsonl").read_text().splitlines()
    return [json.loads(line)["payload"] for line in lines]


def test_every_command_frame_decodes_with_valid_counter_and_checksum(live_run: Path) -> None:
    assert (live_run / "stack.rc").read_text().strip() == "stack rc 0"
    codec = Codec(load_profile("vehicle_stack"))
    sent = _commands(_bus(live_run, stack=True))
    assert len(sent) > 0.8 * 2 * PART_S / 0.2
    rx = codec.checks_of("VS_FORCE_CMD")
    counters = []
    for f in sent:
        values = codec.decode(rx, f.data)  # raises Rejected on a bad checksum
        counters.append(rx.counter.value(values) if rx.counter else 0)
        assert abs(values["FORCE_CMD"]) <= 3000.0
    # consecutive, except across the outage (the commands computed then were not sent)
    steps = [(b - a) % 16 for a, b in itertools.pairwise(counters)]
    assert sum(step != 1 for step in steps) <= 1


def test_nothing_is_sent_while_vcan0_is_down_and_control_comes_back(live_run: Path) -> None:
    down_t, up_t = _time(live_run, "down_t"), _time(live_run, "up_t")
    assert up_t - down_t >= DOWN_S  # vcan0 was down all through [down_t, up_t]
    sent = _bus(live_run, stack=True)
    assert not [f for f in sent if down_t < f.timestamp < up_t]  # candump's kernel time
    after = [f for f in sent if f.timestamp > up_t and f.arbitration_id == CMD_ID]
    assert len(after) > 0.8 * PART_S / 0.2
    dbc = Codec(load_profile("vehicle_stack")).messages["VS_FORCE_CMD"]
    modes = [CommandMode(int(dbc.decode(f.data, decode_choices=False)["MODE"])) for f in after]
    assert modes.count(CommandMode.TRACKING) > 0.5 * len(modes)
    summary = json.loads((live_run / "run.json").read_text())
    bus = summary["bus"]
    assert bus["state"] == "ok" and bus["down_events"] == 1
    # the outage as the stack saw it: at least its retry, and no longer than from before
    # the link went down to the stack's exit (how soon it saw each change depends on the
    # load: under TCG on a busy host it may be late by seconds)
    longest = _time(live_run, "end_t") - _time(live_run, "predown_t")
    assert BusMonitor.retry_s <= bus["down_s"] <= longest
    # the commands it computed while down were held back (counted among the suppressed
    # frames, with the status frames)
    held_back = summary["commands"] - len(_commands(_bus(live_run, stack=True)))
    assert 0 < held_back <= bus["suppressed_frames"]
    assert bus["errors"].get("controller_rx_passive") == 1
    assert summary["frames_rejected"].get("error_frame") == 1
    # every frame on the bus reached the stack, none lost in its socket (+1: the error
    # frame, which candump does not subscribe to)
    assert summary["frames"] == len(_bus(live_run, stack=False)) + 1


def test_health_reports_the_error_frame_the_outage_and_latency(live_run: Path) -> None:
    health = _health(live_run)
    states = [h["bus"]["state"] for h in health]
    assert "error" in states and "down" in states and states[-1] == "ok"
    down = [h for h in health if h["bus"]["state"] == "down"]
    # (the last one may already see the link up: the state follows at the next loop pass)
    assert len(down) >= 2 and down[0]["bus"]["link_up"] is False
    assert down[0]["bus"]["errors"]["controller_rx_passive"] == 1
    # kernel rx timestamps (CLOCK_REALTIME, as time.time()) to the command handed to the
    # bus: positive and finite. No upper bound: under TCG on a busy host the stack falls
    # behind the bus (measured p50 0.3-7 s there, and more on a loaded machine)
    lat = [h["loop_latency"] for h in health if h["loop_latency"]["n"]]
    assert len(lat) > PART_S
    assert all(0 < x["p50_us"] <= x["p99_us"] <= x["max_us"] for x in lat)
    assert all(math.isfinite(x["max_us"]) for x in lat)
    # the rates over each period add up to the frames used
    used = sum(
        rate * (b["t"] - a["t"])
        for a, b in itertools.pairwise(health)
        for rate in b["input_rate_hz"].values()
    )
    assert used == pytest.approx(health[-1]["frames_used"] - health[0]["frames_used"], abs=0.5)
    assert {"VS_WHEEL_SPEEDS", "VS_IMU"} <= set(health[-1]["input_rate_hz"])


def test_live_commands_match_replay_mode(live_run: Path) -> None:
    """Replay mode on the frames the stack received, with their kernel timestamps (candump
    sees the same: the kernel stamps a frame once for every socket)."""
    cfg = Config()
    inputs = _bus(live_run, stack=False)
    write_log(live_run / "inputs.log", inputs)
    offline = run_replay(
        resolve_inputs(
            live_run / "inputs.log",
            cfg,
            map_path=REPLAY / "paper-sim.map.csv",
            route_path=REPLAY / "paper-sim.route.csv",
        ),
        cfg,
        out_log=live_run / "offline.log",
    )
    codec = Codec(load_profile("vehicle_stack"))
    rx = codec.checks_of("VS_FORCE_CMD")

    def forces(frames: list[can.Message]) -> np.ndarray:
        return np.array([codec.decode(rx, f.data)["FORCE_CMD"] for f in frames])

    # the commands on the inputs of the first half (the live ones after them ran on the
    # wall clock, with no inputs)
    first_half_end = max(f.timestamp for f in inputs if f.timestamp < _time(live_run, "down_t"))
    off = _commands(list(can.LogReader(str(live_run / "offline.log"))))
    n = sum(f.timestamp < first_half_end - 0.5 for f in off)
    u_live = forces(_commands(_bus(live_run, stack=True))[:n])
    u_off = forces(off[:n])
    assert offline["control"]["commands"] > 0 and n > 0.8 * PART_S / 0.2
    # the same frames at the same times: the commands agree within a few newtons (a live
    # tick runs on the wall clock when no frame is waiting: a frame apart from replay's)
    err = np.abs(u_live[:n] - u_off[:n])
    assert np.median(err) < 5.0 and np.percentile(err, 95) < 100.0, err.max()
