"""The one way the stack builds a Zenoh config: peer mode, multicast scouting off, explicit
endpoints (docs/design.md)."""

from __future__ import annotations

import json
import socket
from collections.abc import Sequence

import zenoh


def zenoh_config(listen: Sequence[str] = (), connect: Sequence[str] = ()) -> zenoh.Config:
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")
    conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    # retry a connect endpoint that is not up yet every 1 s at most (Zenoh's default backs
    # off to 4 s): a recorder started before the stack joins it within about a second
    conf.insert_json5(
        "connect/retry", "{period_init_ms: 100, period_max_ms: 1000, period_increase_factor: 2}"
    )
    return conf


def free_tcp_endpoint() -> str:
    """``tcp/127.0.0.1:PORT`` with a port free right now (tests, replay --record)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    return f"tcp/127.0.0.1:{port}"
