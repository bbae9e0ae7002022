"""The one exception of the receive path: a frame that cannot be used, and why."""

from __future__ import annotations


class Rejected(Exception):
    """A frame that cannot be used; ``reason`` is the key counted in ``frames_rejected``,
    ``message`` the profile's message it was rejected as (None: rejected before its id
    was found to be one, or by the frame-level checks of ``Codec.lookup``)."""

    def __init__(self, reason: str, message: str | None = None) -> None:
        super().__init__(reason)
        self.reason = reason
        self.message = message
