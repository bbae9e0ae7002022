"""The running stack: one ``Pipeline.process(frame)`` for replay, live and closed loop.

- ``pipeline``: the loop: frames in, command and status frames (and stage messages) out.
- ``replay``: log-driven runs and their metrics (the ``replay`` JSON).
- ``live``: the live loop on a python-can bus.
"""
