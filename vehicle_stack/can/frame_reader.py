"""Decode and check received frames: Python functions generated from the DBC and profile.

Made when the codec is built:

- ``reader(rx)``: per message, ``read(data) -> (values, counter)``, stateless
  (``Codec.decode``): the signals as cantools decodes them (``Message.decode(data,
  decode_choices=False)``), the checksum and the profile's ``valid``/``invalid`` signals
  verified (``Rejected`` otherwise), and the counter field's value (None: no counter).
- ``receiver(messages, other)``: per codec, ``receive(frame, checks) -> (rx, values)``, the
  live path (``Codec.receive``, what ``Pipeline.process`` runs on every frame): a branch
  per message with the same decode and checks and the counter check against the
  ``RxChecks`` state, in one call. A frame no branch expects (an error or remote frame,
  another id or id kind, another length) goes to ``other``, the codec's lookup, which
  rejects it with its reason or finds its message.

A message of plain integer signals (``bit_layout.message_layout``) gets its reader and,
of at most 8 bytes, its branch as Python source, compiled once: one ``int.from_bytes``
per byte order, each signal's shift, mask, sign, scale and offset written in as
literals, the stack's CRC-8 unrolled over its 256-entry table (``checksums.INLINE``;
other schemes are called), no loop over signals. Why generated code: the per-signal loop
of ``bit_layout.decode_frame``, the CRC-8 loop, ``SplitField.value`` and the calls
between lookup, decode and counter check were the live path's time
(docs/benchmarks.md#what-bounds-each-figure); a closure over precomputed tuples still
pays a loop iteration per signal; cantools generates C (``cantools generate_c_source``),
not Python; numba and Cython were measured and not taken (import cost). The source is
registered with ``linecache``: ``inspect.getsource(rx.read)`` shows it, tracebacks and
profiles point into it.

Any other message (multiplexed, float signals, a constant that is not a plain number) is
read by ``read_reference``: ``bit_layout``/cantools, then the checks one by one, the
codec's decode from before the generated functions. tests/can/test_frame_reader.py checks
every generated function against it and against ``RxChecks.check_counter_value``.
"""

from __future__ import annotations

import functools
import hashlib
import linecache
import math
from collections.abc import Callable, Iterable
from typing import TYPE_CHECKING, Any, NamedTuple

import can

from vehicle_stack.can.bit_layout import SignalLayout, decode_frame
from vehicle_stack.can.checksums import INLINE, SOURCE_NAMES
from vehicle_stack.can.fields import SplitField
from vehicle_stack.can.rejected import Rejected

if TYPE_CHECKING:
    from vehicle_stack.can.codec import RxMessage
    from vehicle_stack.can.rx_checks import RxChecks

# values in cantools' order, and the counter field's value (None: no counter)
Reader = Callable[[bytes | bytearray], tuple[dict[str, float], int | None]]
# the message and its values, counter checked
Receiver = Callable[[can.Message, "RxChecks"], tuple["RxMessage", dict[str, float]]]


class _Body(NamedTuple):
    """The generated decode and checks of one message: source lines over ``data``."""

    lines: list[str]
    names: dict[str, object]  # the names the lines use besides the module's
    values: str  # the dict literal of the values
    counter: str | None  # the counter field's value, an expression


def reader(rx: RxMessage) -> Reader:
    """The message's ``read(data)``: generated for plain integer signals, else the
    reference."""
    reference: Reader = functools.partial(read_reference, rx)
    body = _body(rx, "")
    if body is None:
        return reference
    counter = "None" if body.counter is None else body.counter
    lines = [
        "def read(data):",
        f"    if len(data) != {rx.length}:  # not a frame of this message: the reference decides",
        "        return reference(data)",
        *body.lines,
        f"    return {body.values}, {counter}",
    ]
    read: Reader = _compile(f"read {rx.name}", lines, {**body.names, "reference": reference})
    return read


def receiver(messages: Iterable[RxMessage], other: Receiver) -> Receiver:
    """``receive(frame, checks)`` for the messages: one generated function with a branch
    per message that has a generated body (at most 8 bytes: an FD message is left to the
    lookup's fd_frame rule), tried in order of rate, fastest first; every other frame goes
    to ``other``."""
    branches: list[str] = []
    ids: list[int] = []
    names: dict[str, object] = {"other": other}
    fast = [rx for rx in messages if rx.length <= 8]
    fast.sort(key=lambda rx: math.inf if rx.period_s is None else rx.period_s)
    for i, rx in enumerate(fast):
        body = _body(rx, f"_{i}")
        if body is None:
            continue
        names.update(body.names)
        names[f"RX_{i}"] = rx
        ids.append(rx.frame_id)
        kind = "extended" if rx.is_extended else "not extended"
        branches += [
            f"    if frame_id == 0x{rx.frame_id:x} and {kind}:  # {rx.name!r}",
            "        data = frame.data",
            f"        if len(data) != {rx.length}:",
            "            return other(frame, checks)",
            *("    " + line for line in body.lines),
            *("    " + line for line in _counter_check(rx, body.counter)),
            f"        return RX_{i}, {body.values}",
        ]
    if not branches:
        return other
    # an id no branch reads (most of a real car's bus: 91 % of the Genesis log) goes to
    # the lookup at once, not through every branch
    names["BRANCH_IDS"] = frozenset(ids)
    lines = [
        "def receive(frame, checks):",
        "    frame_id, extended = frame.arbitration_id, frame.is_extended_id",
        "    if frame_id not in BRANCH_IDS or frame.is_error_frame or frame.is_remote_frame:",
        "        return other(frame, checks)  # the lookup rejects it, or finds its message",
        *branches,
        "    return other(frame, checks)  # the lookup rejects it, or finds its message",
    ]
    receive: Receiver = _compile("receive", lines, names)
    return receive


def _counter_check(rx: RxMessage, counter: str | None) -> list[str]:
    """``RxChecks.check_counter_value`` in line, on ``checks.last_counter``."""
    if counter is None or rx.counter is None:
        return []
    name = repr(rx.name)
    lines = []
    if not counter.isidentifier():
        lines.append(f"    counter = {counter}")
        counter = "counter"
    modulo = rx.counter.modulo  # a power of two: ``& (modulo - 1)`` is ``% modulo``
    return [
        *lines,
        "    last = checks.last_counter",
        f"    previous = last.get({name})",
        "    if previous is not None:",
        f"        step = ({counter} - previous) & 0x{modulo - 1:x}  # % {modulo}",
        "        if step == 0:",
        f'            raise Rejected("counter_repeat", {name})',
        "        if step != 1:",
        f"            checks.counter_gap({name}, step)",
        f"    last[{name}] = {counter}",
    ]


def _compile(title: str, lines: list[str], names: dict[str, object]) -> Any:
    """Compile the generated function (the first line's name) with the names it uses."""
    source = "\n".join(lines) + "\n"
    namespace: dict[str, object] = {
        **SOURCE_NAMES,
        **names,
        "Rejected": Rejected,
        "from_bytes": int.from_bytes,  # bound once: ``int.from_bytes`` binds it per call
    }
    digest = hashlib.sha256(source.encode()).hexdigest()[:12]
    filename = f"<{title} {digest}>"
    linecache.cache[filename] = (len(source), None, source.splitlines(True), filename)
    exec(compile(source, filename, "exec"), namespace)
    return namespace[lines[0].split()[1].split("(")[0]]


def _body(rx: RxMessage, tag: str) -> _Body | None:
    """Decode and checks of a message of plain integer signals, its names ending in
    ``tag`` (None: another message, or a scale, offset or check value that is not a finite
    int or float)."""
    layout = rx.layout
    if layout is None:
        return None
    n, name = layout.length, repr(rx.name)
    words = {False: "le", True: "be"}
    lines = [
        f'    {words[big]} = from_bytes(data, "{"big" if big else "little"}")'
        for big in sorted({s.big_endian for s in layout.signals})
    ]
    names: dict[str, object] = {}
    variables: dict[str, tuple[str, SignalLayout]] = {}
    for i, sig in enumerate(layout.signals):
        expr = _signal_expr(sig, words[sig.big_endian], 8 * n)
        if expr is None:
            return None
        lines.append(f"    v{i} = {expr}  # {sig.name!r}")
        variables[sig.name] = (f"v{i}", sig)
    ck, ctr, fn = rx.checksum, rx.counter, rx.checksum_fn
    if fn is not None and ck is not None:
        inline = INLINE.get(fn)
        if inline is not None:
            expected = inline(rx.frame_id, n)
        else:
            names[f"checksum_fn{tag}"] = fn
            names[f"CK_MASK{tag}"] = ck.mask
            names[f"CTR_MASK{tag}"] = ctr.mask if ctr is not None else bytes(n)
            args = f"{rx.frame_id}, bytes(data), CK_MASK{tag}, CTR_MASK{tag}"
            expected = f"checksum_fn{tag}({args})"
        lines += [
            f"    if {_field_expr(ck, variables)} != {expected}:",
            f'        raise Rejected("checksum", {name})',
        ]
    for sig_name, wanted in rx.valid:
        var, sig = variables[sig_name]
        literal = _literal(wanted)
        if literal is None:
            return None
        value = f"int({var})" if sig.scaled else var
        lines += [
            f"    if {value} != {literal}:",
            f'        raise Rejected("signal_invalid", {name})',
        ]
    for sig_name, marker in rx.invalid:
        literal = _literal(marker)
        if literal is None:
            return None
        lines += [
            f"    if abs({variables[sig_name][0]} - {literal}) < 1e-9:",
            f'        raise Rejected("signal_invalid", {name})',
        ]
    values = ", ".join(f"{s.name!r}: {variables[s.name][0]}" for s in layout.signals)
    counter = None if ctr is None else _field_expr(ctr, variables)
    return _Body(lines, names, f"{{{values}}}", counter)


def _literal(x: object) -> str | None:
    """A number as the source that gives it back exactly (an int, or a finite float)."""
    if type(x) is int or (type(x) is float and math.isfinite(x)):
        return f"({x!r})"
    return None


def _signal_expr(sig: SignalLayout, word: str, bits: int) -> str | None:
    """``decode_frame``'s value of the signal as an expression over the frame's integer."""
    raw = word if sig.shift == 0 else f"({word} >> {sig.shift})"
    if sig.shift + sig.length < bits:  # the frame's top bits need no mask
        raw = f"({raw} & 0x{(1 << sig.length) - 1:x})"
    if sig.signed:
        sign = f"0x{1 << (sig.length - 1):x}"
        raw = f"(({raw} ^ {sign}) - {sign})"
    if not sig.scaled:
        return raw
    scale, offset = _literal(sig.scale), _literal(sig.offset)
    if scale is None or offset is None:
        return None
    # ``+ offset`` changes nothing when it is zero and can neither turn -0.0 into 0.0 (the
    # scale is positive) nor an int into a float: left out, the same value and type
    exact_without = (
        sig.offset == 0 and sig.scale > 0 and (type(sig.offset) is int or type(sig.scale) is float)
    )
    return f"{raw} * {scale}" if exact_without else f"{raw} * {scale} + {offset}"


def _field_expr(field: SplitField, variables: dict[str, tuple[str, SignalLayout]]) -> str:
    """``SplitField.value`` over the signals' variables."""
    parts, shift = [], 0
    for name, length in zip(field.signals, field.lengths, strict=True):
        var, sig = variables[name]
        if sig.scaled:
            part = f"(int({var}) & 0x{(1 << length) - 1:x})"
        elif sig.signed:
            part = f"({var} & 0x{(1 << length) - 1:x})"
        else:  # a raw unsigned integer of the field's ``length`` bits: already its bits
            part = var
        parts.append(part if shift == 0 else f"({part} << {shift})")
        shift += length
    return " | ".join(parts)


def read_reference(rx: RxMessage, data: bytes | bytearray) -> tuple[dict[str, float], int | None]:
    """Decode and check one frame signal by signal: the reference for the generated readers.

    A message of plain integer signals is read by ``bit_layout``'s shift and mask (the
    same values as cantools); any other goes through cantools. A multiplexed message gives
    the signals its multiplexor selects; a multiplexor value the DBC does not define (an
    OBD-II PID it does not list) is not an error: the frame gives its signals outside the
    multiplexing only."""
    raw = bytes(data)
    layout = rx.layout
    if layout is not None and len(raw) == layout.length:
        values = decode_frame(layout, raw)
    else:
        try:
            decoded = rx.dbc_message.decode(raw, decode_choices=False, scaling=True)
            values = dict(decoded)  # type: ignore[arg-type]
        except Exception:  # cantools: bad length or data for this message
            if rx.mux_base is None or len(raw) != rx.mux_base.length:
                raise Rejected("decode_error", rx.name) from None
            values = decode_frame(rx.mux_base, raw)
    ck, ctr = rx.checksum, rx.counter
    if rx.checksum_fn is not None and ck is not None:
        ctr_mask = ctr.mask if ctr is not None else bytes(len(raw))
        if ck.value(values) != rx.checksum_fn(rx.frame_id, raw, ck.mask, ctr_mask):
            raise Rejected("checksum", rx.name)
    for sig, wanted in rx.valid:  # a multiplexed signal is checked where it is present
        if sig in values and int(values[sig]) != wanted:
            raise Rejected("signal_invalid", rx.name)
    for sig, marker in rx.invalid:
        if sig in values and abs(values[sig] - marker) < 1e-9:
            raise Rejected("signal_invalid", rx.name)
    return values, (ctr.value(values) if ctr is not None else None)
