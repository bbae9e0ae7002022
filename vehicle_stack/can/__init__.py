"""The CAN layer: frames in, typed measurements out; commands out as frames.

- ``codec``: a vehicle profile over its DBC (cantools): id lookup, decode, the live path
  ``Codec.receive`` (``frame_reader``: decode and checks generated per message of plain
  integer signals, ``bit_layout``/cantools for the others), measurements with units and
  signs, command/status frames; ``rejected``: why a frame is not used.
- ``dbc_loader``: loads real-world (opendbc) DBCs, repairing and logging their quirks.
- ``profile``: vehicle profiles (``dbc/profiles/NAME.toml``): where a car carries each
  measurement and where commands go.
- ``rx_checks``, ``checksums``, ``fields``: counters, checksums, split fields, timeouts.
- ``batch_decode``: numpy decoding of a whole log, value for value as cantools.

Imports no telemetry and nothing of the running stack (docs/design.md, import rules).
"""
