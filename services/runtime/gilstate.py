"""Keep the Python thread state of Zenoh's threads between callbacks.

zenoh-python runs a direct callback on Zenoh's own (Rust) thread. To run Python it takes the GIL
through ``PyGILState_Ensure`` and gives it back through ``PyGILState_Release``; on a thread Python
did not create, the first creates a new thread state and the second deletes it again. So every
callback built and freed a thread state: a 16 kB frame stack mapped and unmapped (``mmap``,
``munmap``, page faults), a ``gettid``, the state's own allocations. ``perf trace`` of a 500 Hz
follower of the stack showed one ``mmap`` and one ``munmap`` per tick on Zenoh's thread.

:func:`keep_thread_state`, called at the start of a callback, takes one more ``PyGILState_Ensure``
reference on the thread the first time it runs there and never gives it back: the count no
longer reaches zero when the callback returns, and the thread keeps its state (and with it its
``threading.local`` values) until the process ends. The GIL itself is taken and released as
before. A thread is known by its ``threading.get_ident``: a new thread that reuses the ident of one
that has ended is not kept (only the cost comes back). Services close their sessions before they
exit, so no callback runs while the interpreter shuts down. ``KEEP_THREAD_STATE = False`` turns it
off, to compare.
"""

from __future__ import annotations

import ctypes
import threading

__all__ = ["KEEP_THREAD_STATE", "keep_thread_state"]

KEEP_THREAD_STATE = True

_kept: set[int] = set()
_ensure = ctypes.pythonapi.PyGILState_Ensure  # PyDLL: called with the GIL held, as the C API wants


def keep_thread_state() -> None:
    """From a callback on a foreign thread: keep this thread's Python state after the callback."""
    if not KEEP_THREAD_STATE:
        return
    ident = threading.get_ident()
    if ident not in _kept:
        _ensure()  # the thread's state is current: this only counts one more reference to it
        _kept.add(ident)
