"""Telemetry: the stack's stage messages on Zenoh, recorded to MCAP, plotted.

- ``schemas``: topics and their JSON schemas; ``zenoh_conf``: loopback, no multicast.
- ``publisher``: a bounded, non-blocking publisher (the control thread never waits).
- ``session``: a run recorded through a recorder process; ``recorder``: Zenoh to MCAP.
- ``health``: the health message and its windows; ``report``: the run figure from an MCAP.

Imports nothing of the CAN layer (docs/design.md, import rules).
"""
