"""File I/O at the edge: CAN logs of every python-can format, CSV and TOML files.

- ``logs``: reading and writing CAN logs (candump, ASC, BLF, CSV, TRC, MF4, gzip).
- ``csvio``: the one CSV reader (named columns, line numbers in errors).
- ``tomlconf``: typed dataclasses from TOML.
"""
