"""Ctrl-C and SIGTERM held back by the calling thread's signal mask.

A signal sent to the process goes to a thread that does not block it; one blocked by every
thread waits, pending, until a mask lets it through, and then arrives as usual.  Used where
an exception raised by a signal would be lost (numba's import and first kernel loads go
through LLVM callbacks, which ctypes calls and which print and drop an exception raised in
them: twin._jit, twin.teleop.run) and to start the log's writer thread with both blocked, a
mask it keeps (twin.log.writer).  Imports only the standard library: twin._jit uses it
before numba is imported.
"""

from __future__ import annotations

import signal
import threading

HELD = {signal.SIGINT, signal.SIGTERM}


class signals_masked:
    """SIGINT and SIGTERM blocked in the calling thread until exit, where one sent meanwhile
    arrives; threads started meanwhile inherit the mask and keep it.

    Args:
        main_only: a no-op outside the main thread (where Python runs its handlers).
    """

    def __init__(self, main_only: bool = True) -> None:
        self._main_only = main_only
        self._old = None

    def __enter__(self) -> signals_masked:
        if hasattr(signal, "pthread_sigmask") and (
                not self._main_only or threading.current_thread() is threading.main_thread()):
            self._old = signal.pthread_sigmask(signal.SIG_BLOCK, HELD)
        return self

    def __exit__(self, *exc) -> bool:
        if self._old is not None:
            old, self._old = self._old, None
            signal.pthread_sigmask(signal.SIG_SETMASK, old)  # a held signal arrives now
        return False
