"""The hand-over of a block of rows to a ``RunLogger``'s writer thread, one protocol for both
sides that hand blocks over: Python (``RunLogger.write_block``) and a compiled kernel of
ticks (``twin.log._kernels.hand_over``, called by ``twin.teleop.kernel.run_blocks`` after
each block it runs, so that the loop's thread need not come back to Python for it).

At most one block is in flight: a block is handed over only once the one before it is on
disk, so a killed run loses at most that block and the caller's unhanded rows (the
guarantee of docs/logging.md).  The block in flight is in the one :attr:`Handoff.buffer`.

Shared state, the float64 array :attr:`Handoff.hs` (whole numbers are exact in it):

* ``HS_HANDED``: blocks handed over, by either side; ``HS_ON_DISK``: blocks the writer has
  written (or dropped, after a failure).  A hand-over needs the two equal.  The kernel
  reads ``HS_ON_DISK`` and writes ``HS_HANDED`` as atomic acquire/release accesses
  (twin._ccall), after the buffer and before the wake-up, so the writer that is woken
  reads the whole block.  The Python side's plain numpy accesses are ordered by the GIL
  and, against the kernel's, by x86-64's total store order (the platform the ``ccall``
  calling convention already assumes).
* ``HS_ROWS``, ``HS_T_LAST``: rows handed over and the time of the last (a block starts at
  or after it).
* ``HS_N``: rows of the kernel's block in the buffer.
* ``HS_MAX_BLOCK``: the longest block accepted (s, last row minus first).
* ``HS_OPEN``: 1 while a kernel may hand blocks over; 0 once the logger closes or its
  writer fails (the kernel then stops and Python's next call reports why).

Wake-up: one byte per item on a pipe, in the order handed over: ``TAG_KERNEL`` for a block
in the buffer from a kernel (its ``write(2)`` of one byte, through ``twin._ccall``),
``TAG_ITEM`` for the next item of the Python side's queue.  The writer thread sleeps in
``read(2)`` on it, outside the GIL.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable

import numpy as np

__all__ = ["Handoff", "HS_HANDED", "HS_ON_DISK", "HS_ROWS", "HS_T_LAST", "HS_N",
           "HS_MAX_BLOCK", "HS_OPEN", "HS_SIZE", "TAG_KERNEL", "TAG_ITEM"]

HS_HANDED, HS_ON_DISK, HS_ROWS, HS_T_LAST, HS_N, HS_MAX_BLOCK, HS_OPEN = range(7)
HS_SIZE = 7
TAG_KERNEL = ord("k")
TAG_ITEM = ord("q")
#: Python's wait for the writer polls this often (s): it waits only while the writer is a
#: block behind, which a kernel's hand-over (no Python lock to hold) leaves it at times.
POLL_S = 1e-4


class Handoff:
    """The shared state, the buffer of the block in flight and the wake-up pipe of one
    logger.

    Args:
        width: the columns of a row.
        max_block: the longest block accepted (s).
    """

    def __init__(self, width: int, max_block: float) -> None:
        from twin._ccall import libc_address

        self.hs = np.zeros(HS_SIZE)
        self.hs[HS_MAX_BLOCK] = max_block
        self.buffer = np.empty((100, width))
        self._tag = np.array([TAG_KERNEL], dtype=np.uint8)  # the byte a kernel writes
        write = libc_address("write")
        self.read_fd, self.write_fd = os.pipe()  # last: nothing after it can fail
        #: ``write(fd, &tag, 1)`` for a kernel: the descriptor, the byte, libc's ``write``
        self.wake = np.array([self.write_fd, self._tag.ctypes.data, write], dtype=np.int64)
        self.hs[HS_OPEN] = 1.0

    def kernel_args(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(buffer, hs, wake): what ``twin.log._kernels.hand_over`` takes."""
        return self.buffer, self.hs, self.wake

    def buffer_for(self, n: int) -> np.ndarray:
        """The buffer's first ``n`` rows, grown if it is shorter (only while nothing is in
        flight: the caller waited)."""
        if self.buffer.shape[0] < n:
            self.buffer = np.empty((n, self.buffer.shape[1]))
        return self.buffer[:n]

    def in_flight(self) -> bool:
        """A block is handed over and not yet on disk."""
        return self.hs[HS_ON_DISK] < self.hs[HS_HANDED]

    def wait_on_disk(self, alive: Callable[[], bool]) -> bool:
        """Wait until no block is in flight; False if ``alive()`` says the writer is gone
        meanwhile (checked every 50 ms)."""
        check = time.monotonic() + 0.05
        while self.in_flight():
            time.sleep(POLL_S)
            if time.monotonic() > check:
                if not alive():
                    return False
                check = time.monotonic() + 0.05
        return True

    def tags(self) -> bytes:
        """The writer thread's wait: the tags of the items handed over since the last
        call, in order (blocks until there is one)."""
        return os.read(self.read_fd, 4096)

    def on_disk(self) -> None:
        """The writer has written (or dropped) the block in flight."""
        self.hs[HS_ON_DISK] += 1.0

    def stop_kernels(self) -> None:
        """No more blocks from a kernel (the logger closes, or its writer failed)."""
        self.hs[HS_OPEN] = 0.0

    def close(self) -> None:
        """Close the pipe (after the writer thread ended)."""
        self.stop_kernels()
        self.wake[0] = -1
        for fd in (self.read_fd, self.write_fd):
            try:
                os.close(fd)
            except OSError:
                pass
        self.read_fd = self.write_fd = -1
