"""Commands to the force board and their replies: sequence numbers, matching, retries.

A `CommandMatcher` sends a command with the next tx seq and waits for the ACK or NACK that
names it (message id and seq), and for a follow-up frame when the command has one
(GET_CALIBRATION -> CALIBRATION, HELLO_REQUEST -> HELLO). A command that times out, is
interrupted by a reset or a dropped link, or arrives damaged (NACK bad_crc) is sent again with
a new seq, so a late reply to the old one is counted as unmatched instead of being taken for
the new one's. How to send and how to wait is the `CommandPort`'s business.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any, Protocol

from ..protocol import Codec
from .errors import CommandInterrupted, CommandRefused, CommandTimeout
from .stats import LinkStats
from .transport import LinkError


class CommandPort(Protocol):
    """What the matcher needs of the port under it."""

    def check_usable(self) -> None:
        """Raise the link's error when it can take no command (closed, reader failed)."""
        ...

    def send(self, frame: bytes) -> None:
        """Write a frame; raise CommandInterrupted when the link dropped."""
        ...

    def wait_until(
        self, done: Callable[[], bool], event: threading.Event, timeout_s: float
    ) -> bool:
        """Wait up to timeout_s (s) for done(), which turns true when `event` is set."""
        ...

    def wait_connected(self, timeout_s: float) -> None:
        """Give a reconnect up to timeout_s (s) before a command is sent again."""
        ...


class PendingCommand:
    """A command waiting for its ACK/NACK, and possibly a follow-up frame (HELLO, CALIBRATION)."""

    __slots__ = ("done", "error", "event", "followup", "followup_values", "key", "name", "value")

    def __init__(self, name: str, key: tuple[int, int], followup: str | None) -> None:
        self.name = name
        self.key = key  # (message id, tx seq): what its ACK or NACK names
        self.followup = followup
        self.value: int | None = None  # the ACK's value
        self.followup_values: tuple | None = None
        self.error: LinkError | None = None
        self.done = False
        self.event = threading.Event()

    def finish(self, error: LinkError | None = None) -> None:
        self.error = error
        self.done = True
        self.event.set()


class CommandMatcher:
    """Sends commands through `port` and matches the board's replies to them.

    timeout_s, retries: the defaults of `run`. on_acknowledged(command, value) is called for
    every matched ACK before its waiter wakes, in wire order with the samples, so that what the
    ACK changes (the sample rate) holds when the command returns.
    """

    def __init__(
        self,
        codec: Codec,
        stats: LinkStats,
        port: CommandPort,
        *,
        timeout_s: float,
        retries: int,
        on_acknowledged: Callable[[str, int], None],
    ) -> None:
        spec = codec.spec
        self.timeout_s, self.retries = timeout_s, retries
        self._codec, self._stats, self._port = codec, stats, port
        self._on_acknowledged = on_acknowledged
        self._ids = {m.name: m.id for m in spec.messages}
        self._ack_message, self._nack_message = spec.message("ACK"), spec.message("NACK")
        self._spec = spec
        self._lock = threading.Lock()  # the tx seq and the two tables below
        self._tx_seq = 0
        self._pending: dict[tuple[int, int], PendingCommand] = {}  # waiting for ACK/NACK
        self._followups: dict[int, PendingCommand] = {}  # ACKed, waiting for this message id

    def run(
        self,
        name: str,
        *,
        timeout_s: float | None = None,
        retries: int | None = None,
        followup: str | None = None,
        **fields: Any,
    ) -> PendingCommand:
        """Send command `name` with `fields` and wait (timeout_s, s, per attempt) for its ACK
        and follow-up frame. Retries after a timeout, a lost link or a bad_crc NACK (the
        command was damaged on the way); raises CommandRefused for any other NACK, else the
        last attempt's CommandTimeout or CommandInterrupted."""
        self._port.check_usable()
        timeout_s = self.timeout_s if timeout_s is None else timeout_s
        retries = self.retries if retries is None else retries
        message_id = self._ids[name]
        followup_id = None if followup is None else self._ids[followup]
        last_error: LinkError | None = None
        for _attempt in range(retries + 1):
            with self._lock:
                seq = self._tx_seq
                self._tx_seq = (seq + 1) & 0xFF
                pending = PendingCommand(name, (message_id, seq), followup)
                self._pending[pending.key] = pending
                frame = self._codec.encode(name, seq, **fields)
            try:
                self._port.send(frame)
                answered = self._port.wait_until(
                    lambda pending=pending: pending.done, pending.event, timeout_s
                )
            except CommandInterrupted as error:
                last_error = error
                self._port.wait_connected(timeout_s)
                continue
            finally:
                with self._lock:
                    self._pending.pop(pending.key, None)
                    if followup_id is not None and self._followups.get(followup_id) is pending:
                        del self._followups[followup_id]
            if not answered:
                last_error = CommandTimeout(f"{name}: no answer within {timeout_s:g} s")
                continue
            error = pending.error
            if error is None:
                return pending
            if isinstance(error, CommandRefused) and error.result_name != "bad_crc":
                raise error
            last_error = error
        if isinstance(last_error, CommandTimeout) and retries:
            raise CommandTimeout(
                f"{name}: no answer within {timeout_s:g} s, {retries + 1} times: is the board "
                "still running? (its HELLO/STATUS would show)"
            )
        assert last_error is not None
        raise last_error

    def on_reply(self, message: Any, values: tuple) -> None:
        """An ACK, a NACK, or a frame a command may wait for as its follow-up."""
        if message is self._ack_message:
            self._on_ack(*values)
        elif message is self._nack_message:
            self._on_nack(*values)
        else:
            with self._lock:
                pending = self._followups.pop(message.id, None)
            if pending is not None:
                pending.followup_values = values
                pending.finish()

    def take_hello_request(self) -> PendingCommand | None:
        """The HELLO_REQUEST that a HELLO just received answers, if one waits (taken off the
        tables: the caller finishes it)."""
        hello_id = self._ids["HELLO"]
        with self._lock:
            requested = self._followups.pop(hello_id, None)
            if requested is None:
                # The ACK of HELLO_REQUEST may have been lost while its HELLO got through.
                requested = next(
                    (p for p in self._pending.values() if p.name == "HELLO_REQUEST"), None
                )
                if requested is not None:
                    del self._pending[requested.key]
        return requested

    def interrupt(self, why: str) -> None:
        """Fail every waiting command with CommandInterrupted (`why`: what happened)."""
        with self._lock:
            pending = list(self._pending.values()) + list(self._followups.values())
            self._pending.clear()
            self._followups.clear()
        for command in pending:
            if not command.done:
                command.finish(CommandInterrupted(f"{command.name}: {why} before the answer"))

    def _on_ack(self, command_id: int, command_seq: int, value: int) -> None:
        with self._lock:
            pending = self._pending.pop((command_id, command_seq), None)
            if pending is not None and pending.followup is not None:
                self._followups[self._ids[pending.followup]] = pending
        if pending is None:
            self._stats.unmatched_replies += 1
            return
        pending.value = value
        self._on_acknowledged(pending.name, value)
        if pending.followup is None:
            pending.finish()

    def _on_nack(self, command_id: int, command_seq: int, result_code: int) -> None:
        with self._lock:
            pending = self._pending.pop((command_id, command_seq), None)
        if pending is None:
            self._stats.unmatched_replies += 1  # e.g. frame_error, which names no command
            return
        try:
            result = self._spec.result(result_code)
            name, text = result.name, result.text
        except KeyError:
            name, text = f"code {result_code}", "a result code this host does not know"
        pending.finish(CommandRefused(pending.name, result_code, name, text))
