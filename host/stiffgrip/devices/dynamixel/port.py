"""The SDK's PortHandler with a settable USB latency timer, and the port factory.

dynamixel-sdk's `PortHandler.setPacketTimeout` hard-codes `LATENCY_TIMER = 16` ms: a read waits
tx_time + 2 * 16 ms + 2 ms = 34 ms before it calls a reply missing. That matches an FTDI adapter
left at its default 16 ms latency timer. With the timer set to 1 ms (see host/docs/dynamixel.md)
a silent servo costs about 4 ms instead of 34, which keeps a retry inside one control period.
We subclass rather than patch the module constant, so two buses can differ.

Two more SDK habits are mended here, for every user of the bus:
- The SDK waits for a reply by calling readPort in a tight loop. Each call holds the GIL, so
  the other threads (the force link's reader; in simulation the emulators' pty threads, which
  must answer the very packet being waited for) get it only at Python's 5 ms forced switches:
  measured on the pty rig, the bus emulator's thread then ran in slices up to 88 ms apart and
  whole transactions timed out 6 times in a row. A read that finds nothing therefore waits in
  select (up to `wait_s`), which releases the GIL until a byte arrives.
- `clearPort`, which the SDK calls before each packet it sends, also drops what is left in the
  input: dynamixel-sdk 3.x only drains the output, so the reply to an attempt that had timed
  out stayed queued and was taken as the answer to a later packet to that servo (a ping then
  failed inside the SDK with an IndexError on the stale, empty reply).
"""

from __future__ import annotations

import select

from dynamixel_sdk import PortHandler

SDK_LATENCY_TIMER_MS = 16.0  # the SDK's hard-coded value (FTDI's default)
LOW_LATENCY_TIMER_MS = 1.0  # FTDI latency_timer = 1, or a CDC-ACM / pty port
SDK_TIMEOUT_MARGIN_MS = 2.0  # the SDK's fixed extra margin


class LowLatencyPortHandler(PortHandler):
    """PortHandler whose reply timeout assumes `latency_timer_ms` (ms) of adapter latency, and
    whose empty reads wait for the port (select, up to `wait_s`, s) instead of spinning."""

    wait_s = 0.5e-3

    def __init__(self, port_name: str, latency_timer_ms: float = LOW_LATENCY_TIMER_MS) -> None:
        super().__init__(port_name)
        if latency_timer_ms < 0:
            raise ValueError(f"latency_timer_ms = {latency_timer_ms}: must be >= 0")
        self.latency_timer_ms = latency_timer_ms

    def setPacketTimeout(self, packet_length: int) -> None:
        self.packet_start_time = self.getCurrentTime()
        self.packet_timeout = (self.tx_time_per_byte * packet_length
                               + 2.0 * self.latency_timer_ms + SDK_TIMEOUT_MARGIN_MS)

    def change_baud(self, baud: int) -> None:
        """Switch the open port to baud (bps) in place. The SDK's setBaudRate closes and
        reopens the port, which a pty's emulator sees as the client leaving (it then drops
        the replies until it notices the client is back)."""
        self.ser.baudrate = baud  # pyserial reconfigures the open port
        self.baudrate = baud
        self.tx_time_per_byte = (1000.0 / baud) * 10.0

    def clearPort(self) -> None:
        super().clearPort()
        self.ser.reset_input_buffer()

    def readPort(self, length: int) -> bytes:
        if not self.ser.in_waiting:
            select.select([self.ser.fileno()], [], [], self.wait_s)
        return super().readPort(length)
