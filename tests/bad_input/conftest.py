"""The CLI's INFO logs are part of what a bad-input run prints on stderr."""

from tests.bad_input.helpers import _info_logs  # noqa: F401  (autouse fixture)
