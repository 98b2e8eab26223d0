"""Serial mode of ``mock_hardware``: the firmware on a pty, paced at the baud.

A pty pair is created and its slave end linked at ``serial_port``.  The path must be free or
hold a symlink to a pty (``/dev/pts/*``, a link an earlier mock left): anything else, a file
or a device node, is refused and never touched.  The link is created atomically (a
temporary link renamed over the path) and at exit only our own link is removed.

One thread runs at the plant rate: it lets received bytes through no faster than the wire
would carry them, steps the plant, and writes the firmware's frames byte by byte at 10 bits
per byte of the configured baud, so 9600 bps timing is real even though a pty itself has no
baud rate.  The wire runs on the plant's clock: when the thread is late and catches up,
frames go out back to back, each still one frame time of plant apart.

Faults are injected on demand (``LinkFaults``): garbage bytes, bit flips, dropped frames, a
stalled link, and disconnect / reconnect of the device.
"""

from collections import deque
from dataclasses import dataclass
import os
import random
import threading
import time
import traceback
import tty
from typing import Callable, Dict, Optional

from uwmanip_control.core.arm_description import description
from uwmanip_control.core.joint_limits import pairs
from uwmanip_driver.link import protocol
from uwmanip_driver.mock.firmware import ServoFirmware
from uwmanip_driver.mock.periodic import run_periodic
from uwmanip_driver.mock.runtime import MockRuntime


PTY_DIR = '/dev/pts/'


class PtyPathError(ValueError):
    """``serial_port`` names something that is not ours to replace."""


@dataclass
class LinkFaults:
    """Probabilities are per frame sent by the firmware."""

    garbage_prob: float = 0.0  # insert 1-20 random bytes before the frame
    bitflip_prob: float = 0.0  # flip one random bit of the frame
    drop_prob: float = 0.0  # do not send the frame (its SEQ is used up)
    stall: bool = False  # stop transmitting and stop reading
    seed: int = 0


class PtyLink:
    """The firmware on a pty linked at ``path``, paced at ``baud``, over a MockRuntime."""

    def __init__(self, runtime: MockRuntime, path: str, baud: int,
                 on_failure: Optional[Callable[[str], None]] = None) -> None:
        self.runtime = runtime
        self.on_failure = on_failure  # called from the link's thread if it dies
        self.error: Optional[str] = None
        self.path = path
        self.byte_time = protocol.byte_time(baud)
        self.firmware = ServoFirmware(runtime.arm, position_limits=pairs(
            description().position_limits), host_grace=(
                2 * protocol.frame_time(protocol.FrameType.STATE, baud) +
                protocol.frame_time(protocol.FrameType.COMMAND, baud)), gripper=runtime.gripper)
        self.faults = LinkFaults()
        self._rng = random.Random(0)
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self.counters: Dict[str, int] = {'frames_sent': 0, 'frames_dropped': 0,
                                         'bits_flipped': 0, 'garbage_bytes': 0,
                                         'disconnects': 0, 'bytes_in': 0, 'bytes_out': 0}
        self._master = -1
        self._slave = -1
        self._target = ''
        self._reconnect_at = 0.0
        self._open_pty()
        self._thread = threading.Thread(target=self._loop, daemon=True, name='mock_firmware')
        self._thread.start()

    # ------------------------------------------------------------------ the device
    def _check_path(self) -> None:
        """Refuse a path that holds anything but a pty symlink (PtyPathError)."""
        path = self.path
        if not os.path.lexists(path):
            return
        if not os.path.islink(path) or not os.readlink(path).startswith(PTY_DIR):
            raise PtyPathError(f'serial_port {path!r} exists and is not a symlink to a pty '
                               f'({PTY_DIR}*): refusing to replace it')

    def _open_pty(self) -> None:
        self._check_path()
        master, slave = os.openpty()
        tty.setraw(slave)
        os.set_blocking(master, False)
        tmp = f'{self.path}.{os.getpid()}.tmp'
        if os.path.lexists(tmp):
            os.unlink(tmp)
        self._target = os.ttyname(slave)
        os.symlink(self._target, tmp)
        os.replace(tmp, self.path)
        self._master, self._slave = master, slave
        self._rx = deque()
        self._rx_free = 0.0
        self._tx = b''
        self._tx_sent = 0
        self._tx_start = self.runtime.sim_time

    def _close_pty(self) -> None:
        for fd in (self._master, self._slave):
            if fd >= 0:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._master = self._slave = -1
        if os.path.islink(self.path) and os.readlink(self.path) == self._target:
            os.unlink(self.path)  # only our own link

    def disconnect(self, seconds: float) -> None:
        """Unplug the device for ``seconds``: the pty goes away, then a new one appears."""
        with self._lock:
            self._close_pty()
            self.counters['disconnects'] += 1
            self._reconnect_at = time.monotonic() + seconds

    # ------------------------------------------------------------------ the loop
    def _loop(self) -> None:
        try:
            run_periodic(self.runtime.dt, self._stop, self._tick)
        except (ArithmeticError, OSError, ValueError, RuntimeError) as err:
            self.error = f'{type(err).__name__}: {err}\n{traceback.format_exc()}'
            if self.on_failure is not None:
                self.on_failure(self.error)

    def _tick(self, now: float, late: bool) -> None:
        """One plant step; the wire is paced on the plant's clock, not the wall's.

        A tick that runs late (the process was descheduled) is caught up by run_periodic
        back to back: the plant then advances faster than the wall clock for a while.  Paced on
        the plant's clock, the frames of that stretch go out back to back too, each sampled one
        frame time of plant after the last, as a real board samples them; the host sees them
        arrive in a burst, which is what a late reader sees of a real link.  Paced on the wall
        clock, one frame would span the whole catch-up and the arm seem to jump.
        """
        rt = self.runtime
        with self._lock:
            if self._master < 0:
                if self._reconnect_at and now >= self._reconnect_at:
                    self._reconnect_at = 0.0
                    self._open_pty()
            rt.late += late
            with rt.lock:
                t = rt.sim_time
            if self._master >= 0:
                self._receive(t)
            with rt.lock:
                rt.step(self.firmware.step)
            if self._master >= 0 and not self.faults.stall:
                self._transmit(t)

    def _receive(self, now: float) -> None:
        if self.faults.stall:
            return
        try:
            data = os.read(self._master, 4096)
        except (BlockingIOError, InterruptedError):
            data = b''
        except OSError:  # the other end closed: keep the pty for the next open
            data = b''
        for b in data:
            self._rx_free = max(now, self._rx_free) + self.byte_time
            self._rx.append((self._rx_free, b))
        self.counters['bytes_in'] += len(data)
        ready = bytearray()
        while self._rx and self._rx[0][0] <= now:
            ready.append(self._rx.popleft()[1])
        if ready:
            with self.runtime.lock:
                self.firmware.receive(bytes(ready), self.runtime.sim_time)

    def _next_frame(self, t: float) -> bytes:
        f = self.faults
        rng = self._rng
        while True:
            with self.runtime.lock:
                frame = self.firmware.next_frame(t)
            if f.drop_prob and rng.random() < f.drop_prob:
                self.counters['frames_dropped'] += 1
                continue
            break
        if f.bitflip_prob and rng.random() < f.bitflip_prob:
            bad = bytearray(frame)
            bit = rng.randrange(len(bad) * 8)
            bad[bit // 8] ^= 1 << (bit % 8)
            frame = bytes(bad)
            self.counters['bits_flipped'] += 1
        if f.garbage_prob and rng.random() < f.garbage_prob:
            junk = bytes(rng.randrange(256) for _ in range(rng.randint(1, 20)))
            frame = junk + frame
            self.counters['garbage_bytes'] += len(junk)
        self.counters['frames_sent'] += 1
        return frame

    def _transmit(self, now: float) -> None:
        """Write the bytes of the current frame that are due by ``now`` [s, plant clock]."""
        if self._tx_sent >= len(self._tx):
            # Back to back: the next frame starts when the last one ended on the wire.
            end = self._tx_start + len(self._tx) * self.byte_time
            self._tx_start = end if now - end < 2 * self.byte_time else now
            self._tx = self._next_frame(now)
            self._tx_sent = 0
        due = min(len(self._tx), int((now - self._tx_start) / self.byte_time) + 1)
        if due > self._tx_sent:
            chunk = self._tx[self._tx_sent:due]
            try:
                n = os.write(self._master, chunk)
            except (BlockingIOError, InterruptedError):
                n = 0  # nobody is reading and the pty buffer is full: the bytes wait
            except OSError:
                n = len(chunk)  # no reader attached: the bytes fall off the wire
            self._tx_sent += n
            self.counters['bytes_out'] += n

    # ------------------------------------------------------------------ control
    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        with self._lock:
            self._close_pty()

    def diagnostics(self) -> Dict[str, object]:
        fw = self.firmware
        out = {f'serial_{k}': v for k, v in self.counters.items()}
        out['serial_port'] = self.path
        out['serial_rx_errors'] = fw.decoder.error_total
        out['serial_rx_frames'] = fw.decoder.frames
        out['gripper_position_rad'] = round(fw.gripper.position, 4)
        for why, n in fw.ignored_commands.items():
            out[f'firmware_ignored_commands_{why}'] = n
        out['firmware_in_flight_commands'] = fw.in_flight_commands
        return out
