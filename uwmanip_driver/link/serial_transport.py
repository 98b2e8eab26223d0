"""pyserial transport with reconnect: exclusive open, timeouts, capped exponential backoff.

The transport owns the port.  ``read`` and ``write`` never raise on a lost device: a
SerialException or OSError (a USB adapter unplugged makes pyserial raise "device reports
readiness to read but returned no data") closes the port and schedules a reconnect.
``reconnect_wait`` then sleeps on an Event (no busy loop) for the backoff delay, doubling it
up to ``max_delay``, and resets it after a successful open.
"""

from dataclasses import dataclass
import os
import threading
import time
from typing import Callable, Optional

import serial

BY_ID = '/dev/serial/by-id'  # udev's stable names of serial devices


def stable_name(port: str, by_id: str = BY_ID) -> str:
    """Return the port's stable ``/dev/serial/by-id/...`` name (``port`` if it has none).

    A port given as ``/dev/ttyUSB0`` is named by the by-id link that points to it, so two
    arms on one computer are told apart whatever order they were plugged in.
    """
    if os.path.dirname(os.path.abspath(port)) == os.path.abspath(by_id):
        return port
    try:
        names = sorted(os.listdir(by_id))
    except OSError:
        return port
    target = os.path.realpath(port)
    for name in names:
        path = os.path.join(by_id, name)
        if os.path.realpath(path) == target:
            return path
    return port


@dataclass
class Backoff:
    """Capped exponential backoff [s]."""

    initial: float = 0.1
    maximum: float = 5.0
    factor: float = 2.0

    def __post_init__(self) -> None:
        if not (0.0 < self.initial <= self.maximum) or self.factor < 1.0:
            raise ValueError(f'backoff initial={self.initial}, maximum={self.maximum}, '
                             f'factor={self.factor}: need 0 < initial <= maximum, factor >= 1')
        self._next = self.initial

    def next_delay(self) -> float:
        d = self._next
        self._next = min(self.maximum, self._next * self.factor)
        return d

    def reset(self) -> None:
        self._next = self.initial


class SerialTransport:
    """One serial port, reopened on failure."""

    def __init__(self, port: str, baud: int, read_timeout: float = 0.02,
                 write_timeout: float = 0.1, backoff: Optional[Backoff] = None,
                 opener: Callable[..., serial.SerialBase] = serial.Serial,
                 on_state: Optional[Callable[[bool, str], None]] = None) -> None:
        self.port = port
        self.baud = baud
        self.read_timeout = read_timeout
        self.write_timeout = write_timeout
        self.backoff = backoff or Backoff()
        self._opener = opener
        self._serial: Optional[serial.SerialBase] = None
        self._lock = threading.Lock()
        self._on_state = on_state
        self.reconnects = 0
        self.failures = 0
        self.last_error = ''
        self.bytes_in = 0
        self.bytes_out = 0

    @property
    def connected(self) -> bool:
        return self._serial is not None

    def connect(self) -> bool:
        """Try once to open the port; True on success."""
        try:
            ser = self._opener(self.port, self.baud, timeout=self.read_timeout,
                               write_timeout=self.write_timeout, exclusive=True)
        except (serial.SerialException, OSError, ValueError) as err:
            self.failures += 1
            self.last_error = str(err)
            return False
        with self._lock:
            self._serial = ser
        if self.failures or self.reconnects:
            self.reconnects += 1
        self.backoff.reset()
        if self._on_state:
            self._on_state(True, f'opened {self.port} at {self.baud} bit/s')
        return True

    def _detach(self, flush: bool) -> bool:
        """Take the port out of use and close it; False if none was open.

        A port whose device is gone may fail to flush or close: that is not an error here.
        """
        with self._lock:
            ser, self._serial = self._serial, None
        if ser is None:
            return False
        try:
            if flush:
                ser.flush()
            ser.close()
        except (serial.SerialException, OSError):
            pass
        return True

    def _lost(self, err: Exception) -> None:
        if self._detach(flush=False):
            self.failures += 1
            self.last_error = str(err)
            if self._on_state:
                self._on_state(False, f'{self.port} lost: {err}')

    def reconnect_wait(self, stop: threading.Event) -> bool:
        """Wait one backoff delay (interruptible by ``stop``), then try to open."""
        if stop.wait(self.backoff.next_delay()):
            return False
        return self.connect()

    def read(self) -> bytes:
        """Whatever arrived (blocks up to read_timeout); b'' when closed or lost."""
        ser = self._serial
        if ser is None:
            return b''
        try:
            data = ser.read(max(1, ser.in_waiting))
        except (serial.SerialException, OSError) as err:
            self._lost(err)
            return b''
        self.bytes_in += len(data)
        return data

    def write(self, data: bytes) -> bool:
        """Send a frame; False if the port is closed or the write failed or timed out."""
        ser = self._serial
        if ser is None:
            return False
        try:
            ser.write(data)
        except serial.SerialTimeoutException as err:
            self.last_error = f'write timeout: {err}'
            return False
        except (serial.SerialException, OSError) as err:
            self._lost(err)
            return False
        self.bytes_out += len(data)
        return True

    def close(self) -> None:
        """Send what is queued, then release the port (for shutdown)."""
        self._detach(flush=True)

    def wait_open(self, stop: threading.Event, timeout: float) -> bool:
        """Keep trying (with backoff) until open, stopped, or ``timeout`` [s] passes."""
        end = time.monotonic() + timeout
        while not self.connected and not stop.is_set() and time.monotonic() < end:
            if not self.connect():
                stop.wait(min(self.backoff.next_delay(), max(0.0, end - time.monotonic())))
        return self.connected
