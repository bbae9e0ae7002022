"""The stack live on a real kernel vcan0, with can-utils as the outside peers.

Where this machine's kernel has CAN (``/sys/class/net/vcan0`` or the modules load), the
test runs directly; otherwise it runs inside scripts/vcan_vm.sh (Debian's kernel under
QEMU). In there: ``canplayer`` plays the first 40 s of the bundled paper-sim drive into
vcan0, ``vehicle-stack run --interface socketcan --channel vcan0`` drives on it, and
``candump -L`` records what the stack sends. Every command frame must decode with a valid
counter and checksum, and the forces must match replay mode's.
"""

from __future__ import annotations

import itertools
import shutil
import subprocess
import sys
from pathlib import Path

import can
import numpy as np
import pytest

from vehicle_stack.can.codec import Codec
from vehicle_stack.can.profile import load_profile
from vehicle_stack.config import Config
from vehicle_stack.logs import read_log, write_log
from vehicle_stack.replay import resolve_inputs, run_replay

ROOT = Path(__file__).resolve().parents[1]
REPLAY = ROOT / "replay"
SECONDS = 40.0

pytestmark = pytest.mark.vcan

INNER = r"""
set -u
out={out}
candump -L vcan0,200:7FF,300:7FF > $out/stack.log 2>$out/candump.err &
dump=$!
PYTHONDONTWRITEBYTECODE=1 {python} -m vehicle_stack run --interface socketcan --channel vcan0 \
    --map {map} --route {route} > $out/run.out 2> $out/run.err &
stack=$!
for i in $(seq 1 240); do
    grep -q "running on socketcan:vcan0" $out/run.err && break; sleep 0.5
done
canplayer -I {log} vcan0=vcan0
sleep 1
kill -INT $stack; wait $stack; echo "stack rc $?" > $out/stack.rc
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
    short = out / "drive.log"
    write_log(short, [f for f in frames if f.timestamp - t0 < SECONDS])
    inner = INNER.format(
        out=out,
        python=sys.executable,
        log=short,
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


def test_every_command_frame_decodes_with_valid_counter_and_checksum(live_run: Path) -> None:
    assert (live_run / "stack.rc").read_text().strip() == "stack rc 0"
    codec = Codec(load_profile("vehicle_stack"))
    sent = [f for f in can.LogReader(str(live_run / "stack.log")) if f.arbitration_id == 0x200]
    assert len(sent) > 0.8 * SECONDS / 0.2
    rx = codec.checks_of("VS_FORCE_CMD")
    counters = []
    for f in sent:
        values = codec.decode(rx, f.data)  # raises Rejected on a bad checksum
        counters.append(rx.counter.value(values) if rx.counter else 0)
        assert abs(values["FORCE_CMD"]) <= 3000.0
    assert all((b - a) % 16 == 1 for a, b in itertools.pairwise(counters))


def test_live_commands_match_replay_mode(live_run: Path) -> None:
    cfg = Config()
    offline = run_replay(
        resolve_inputs(
            live_run / "drive.log",
            cfg,
            map_path=REPLAY / "paper-sim.map.csv",
            route_path=REPLAY / "paper-sim.route.csv",
        ),
        cfg,
        out_log=live_run / "offline.log",
    )
    codec = Codec(load_profile("vehicle_stack"))
    rx = codec.checks_of("VS_FORCE_CMD")

    def forces(path: Path) -> np.ndarray:
        cmds = [f for f in can.LogReader(str(path)) if f.arbitration_id == 0x200]
        return np.array([codec.decode(rx, f.data)["FORCE_CMD"] for f in cmds])

    u_live = forces(live_run / "stack.log")
    u_off = forces(live_run / "offline.log")
    assert offline["control"]["commands"] > 0
    n = min(len(u_live), len(u_off)) - 2  # the live run ends with its stop command
    # the same inputs at the same rate: commands agree within a few newtons (the live
    # clock is the kernel's rx time, so ticks can fall a frame apart)
    err = np.abs(u_live[:n] - u_off[:n])
    assert np.median(err) < 5.0 and np.percentile(err, 95) < 100.0, err.max()
