"""Simulation: the plant, its sensors and the stack's bus, seeded and deterministic.

- ``plant`` (paper Eq. 7), ``driver``, ``sensors``, ``scenarios``: a drive, open loop.
- ``run``: a scenario to frames on the stack's bus; ``export``: to a CAN log + manifest.
- ``closed_loop``: the whole stack in the loop with the plant; ``faults``: injected faults.
"""
