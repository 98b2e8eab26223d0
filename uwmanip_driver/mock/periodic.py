"""A fixed-rate loop on the steady clock, for the mock's 1 kHz threads."""

import threading
import time
from typing import Callable

LATE_S = 0.0005  # a tick more than 0.5 ms after its deadline counts as late
RESYNC_S = 0.1  # a loop this far behind (suspended) restarts its schedule


def run_periodic(period: float, stop: threading.Event,
                 tick: Callable[[float, bool], None]) -> int:
    """Call ``tick(now, late)`` every ``period`` [s] on absolute deadlines until ``stop``.

    Sleeps to each deadline (no busy wait); ``late`` is True when the tick runs more than
    LATE_S after its deadline.  Missed ticks are caught up unless the loop fell RESYNC_S
    behind (suspended), when the schedule restarts.  Returns the number of late ticks.
    """
    late = 0
    next_t = time.monotonic() + period
    while not stop.is_set():
        now = time.monotonic()
        if now < next_t:
            time.sleep(next_t - now)
            continue
        is_late = now - next_t > LATE_S
        late += is_late
        tick(now, is_late)
        next_t += period
        if now - next_t > RESYNC_S:
            next_t = now + period
    return late
