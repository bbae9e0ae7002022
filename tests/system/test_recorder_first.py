"""The recorder first, then the stack: every command frame is in the MCAP.

``vehicle-stack record`` is started before anything listens on its connect endpoint; then
the live stack (``run_loop`` on a python-can virtual bus fed by a thread at the drive's
real pace) opens its publisher on that endpoint, waits (bounded) for the recorder as
``run`` does, and controls. A recorder started after the stack gets the start from the
advanced publishers' cache. A gap the recorder cannot recover is reported. Read back with
the official ``mcap`` reader."""

from __future__ import annotations

import contextlib
import json
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import can
import pytest
from mcap.reader import make_reader

from tests.conftest import REPLAY_DIR, default_sigint, make_pipeline
from vehicle_stack.can.codec import Codec
from vehicle_stack.config import Config, TelemetryConfig
from vehicle_stack.io.logs import read_log
from vehicle_stack.planning.reference import References
from vehicle_stack.stack.live import run_loop
from vehicle_stack.telemetry.publisher import make_publisher
from vehicle_stack.telemetry.recorder import METADATA_NAME, read_mcap, stats_key
from vehicle_stack.telemetry.zenoh_conf import free_tcp_endpoint

RUN_S = 5.0


def _recorder_first(
    tmp_path: Path,
    codec: Codec,
    refs: References,
    cache: int,
    wait_s: float,
    recorder_after_s: float = 0.0,
) -> dict:
    """``recorder_after_s`` > 0: the recorder is started that long after the stack."""
    endpoint = free_tcp_endpoint()
    out = tmp_path / f"first-{cache}.mcap"
    cmd = [sys.executable, "-m", "vehicle_stack", "record", "--out", str(out)]
    cmd += ["--connect", endpoint, "--flush-s", "0.2"]
    procs: list[subprocess.Popen[str]] = []
    if recorder_after_s <= 0:
        procs.append(
            subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True, preexec_fn=default_sigint)
        )
        time.sleep(2.0)  # the recorder is up, retrying its connection to the stack
    config = Config(telemetry=TelemetryConfig(listen=(endpoint,), cache_samples=cache))
    pub = make_publisher(config, "vehicle_stack")
    assert pub is not None
    waited = pub.wait_subscribers(wait_s)  # as run does before control starts
    pipeline = make_pipeline(config, codec, refs)
    pipeline.publish = pub.publish
    channel = f"vs-first-{cache}"
    stack_bus = can.Bus(interface="virtual", channel=channel)
    peer = can.Bus(interface="virtual", channel=channel)
    sent: list[can.Message] = []
    stop = threading.Event()
    loop = threading.Thread(target=run_loop, args=(stack_bus, pipeline, stop))
    loop.start()
    frames = list(read_log(REPLAY_DIR / "paper-sim.log"))
    t0 = frames[0].timestamp
    start = time.perf_counter()
    try:
        for f in frames:
            rel = f.timestamp - t0
            if rel >= RUN_S:
                break
            if not procs and rel >= recorder_after_s:
                procs.append(
                    subprocess.Popen(
                        cmd, stdout=subprocess.PIPE, text=True, preexec_fn=default_sigint
                    )
                )
                # the stack goes on only once the recorder is up (it answers its stats
                # query): a loaded host can take longer to start it than the run lasts,
                # and a recorder joining after the stack has ended is another case
                up = time.monotonic() + 60.0
                while not pub.query(stats_key(procs[0].pid)) and time.monotonic() < up:
                    time.sleep(0.1)
                start = time.perf_counter() - rel
            delay = start + rel - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            peer.send(f)
            while (m := peer.recv(timeout=0)) is not None:
                sent.append(m)
    finally:
        stop.set()
        loop.join(timeout=10)
        while (m := peer.recv(timeout=0.2)) is not None:
            sent.append(m)
        stack_bus.shutdown()
        peer.shutdown()
        pub.drain()
        published = pub.count
        proc = procs[0]
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline:
            stats = [json.loads(d) for d in pub.query(stats_key(proc.pid))]
            if stats and stats[0]["received"] >= published:
                break
            time.sleep(0.1)
        proc.send_signal(signal.SIGINT)
        stdout, _ = proc.communicate(timeout=30)
        pub.close()
    cmd_id = codec.messages["VS_FORCE_CMD"].frame_id
    recorded = [r.json() for r in read_mcap(out) if r.topic.endswith("/command")]
    with out.open("rb") as f:
        meta = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    return {
        "command_frames": sum(m.arbitration_id == cmd_id for m in sent),
        "commands": pipeline.control.n_commands,
        "recorded_commands": len(recorded),
        "published": published,
        "waited_s": waited,
        "result": json.loads(stdout.strip().splitlines()[-1]),
        "metadata": meta.get(METADATA_NAME),
    }


def test_a_recorder_up_before_the_stack_records_every_command(
    tmp_path: Path, codec: Codec, paper_references: References
) -> None:
    r = _recorder_first(tmp_path, codec, paper_references, cache=2000, wait_s=2.0)
    print(json.dumps({k: v for k, v in r.items() if k != "result"}))  # the figures (pytest -s)
    assert r["commands"] >= 20
    assert r["recorded_commands"] == r["commands"]  # zero missing
    assert r["command_frames"] >= r["commands"]
    assert r["waited_s"] is not None and r["waited_s"] < 2.0
    assert r["result"]["messages"] == r["published"]  # every topic, not only the commands
    assert r["result"]["missed"] == 0 and r["result"]["gaps"] == []
    assert r["metadata"] == {"missed": "0", "gaps": "[]"}


def test_a_recorder_started_after_the_stack_gets_the_start_from_the_cache(
    tmp_path: Path, codec: Codec, paper_references: References
) -> None:
    """The stack runs 1.5 s before the recorder is even started (no wait; the stack goes
    on once the recorder is up): the advanced publishers' cache and the recorder's history
    query give it the start."""
    r = _recorder_first(tmp_path, codec, paper_references, 2000, 0.0, recorder_after_s=1.5)
    print(json.dumps({k: v for k, v in r.items() if k != "result"}))
    assert r["recorded_commands"] == r["commands"] >= 20
    assert r["result"]["messages"] == r["published"]


class _CuttableLink:
    """A loopback TCP relay between the recorder and the stack's listen port, whose
    connections can be cut (the recorder's Zenoh link goes down and comes back)."""

    def __init__(self, target_port: int) -> None:
        self.target = target_port
        self.server = socket.socket()
        self.server.bind(("127.0.0.1", 0))
        self.server.listen(4)
        self.endpoint = f"tcp/127.0.0.1:{self.server.getsockname()[1]}"
        self.accepting = True
        self.socks: list[socket.socket] = []
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self) -> None:
        while True:
            try:
                client, _ = self.server.accept()
            except OSError:
                return
            if not self.accepting:
                client.close()
                continue
            upstream = socket.create_connection(("127.0.0.1", self.target))
            self.socks += [client, upstream]
            for a, b in ((client, upstream), (upstream, client)):
                threading.Thread(target=self._pipe, args=(a, b), daemon=True).start()

    @staticmethod
    def _pipe(a: socket.socket, b: socket.socket) -> None:
        try:
            while data := a.recv(65536):
                b.sendall(data)
        except OSError:
            pass
        for sock in (a, b):
            with contextlib.suppress(OSError):
                sock.close()

    def cut(self) -> None:
        self.accepting = False
        for sock in self.socks:
            with contextlib.suppress(OSError):
                sock.shutdown(socket.SHUT_RDWR)
                sock.close()
        self.socks = []

    def close(self) -> None:
        self.cut()
        self.server.close()


@pytest.mark.parametrize("cache", [1, 2000])
def test_a_gap_the_recorder_cannot_recover_is_reported(tmp_path: Path, cache: int) -> None:
    """The recorder's link is cut for 2 s in a 6 s stream at 100 msg/s. With the cache
    the advanced subscriber fetches what it missed: all recorded. With a 1-sample cache it
    cannot: the sample-miss listener reports the rest, in the exit JSON and the MCAP
    metadata, and received + missed = published."""
    from vehicle_stack.telemetry.publisher import TelemetryPublisher
    from vehicle_stack.telemetry.recorder import Recorder

    endpoint = free_tcp_endpoint()
    pub = TelemetryPublisher("gap", listen=[endpoint], cache_samples=cache, topics=("health",))
    link = _CuttableLink(int(endpoint.rsplit(":", 1)[1]))
    out = tmp_path / f"gap-{cache}.mcap"
    rec = Recorder(out, connect=[link.endpoint], flush_s=0.2)
    result: dict = {}
    writer = threading.Thread(target=lambda: result.update(rec.run()))
    writer.start()
    try:
        assert pub.wait_matched(10.0)
        for i in range(600):
            if i == 100:
                link.cut()
            if i == 300:
                link.accepting = True  # the recorder's retries get through again
            pub.publish("health", {"t": i * 0.01, "t_ns": i * 10_000_000, "i": i})
            time.sleep(0.01)
        pub.drain()
        deadline = time.monotonic() + 15.0
        while rec.received + rec.missed < 600 and time.monotonic() < deadline:
            time.sleep(0.1)
    finally:
        rec.stop()
        writer.join()
        pub.close()
        link.close()
    with out.open("rb") as f:
        meta = {m.name: m.metadata for m in make_reader(f).iter_metadata()}[METADATA_NAME]
    print(json.dumps({"cache": cache, "messages": result["messages"], "missed": rec.missed}))
    assert result["messages"] + result["missed"] == 600
    assert meta["missed"] == str(result["missed"])
    assert len(json.loads(meta["gaps"])) == len(result["gaps"])
    if cache > 1:
        assert result["missed"] == 0 and result["messages"] == 600
    else:
        assert result["missed"] >= 100 and result["gaps"][0]["missed"] >= 1
