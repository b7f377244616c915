"""A direct callback's thread keeps its Python state between callbacks (one state, not one per message)."""

import os
import subprocess
import sys

from tests.conftest import CHILD_ROUTER_AND_TWO_CLIENTS, free_port

# a real router, a publisher session and a subscriber session whose direct callback notes whether
# a threading.local value set by an earlier callback is still there (it lives in the thread state)
_CHILD = (
    CHILD_ROUTER_AND_TWO_CLIENTS
    + """
import sys, threading
from services.runtime import gilstate
from services.runtime.session import direct
gilstate.KEEP_THREAD_STATE = sys.argv[1] == "keep"
local = threading.local()
seen = []
def on(smp):
    foreign = isinstance(threading.current_thread(), threading._DummyThread)
    seen.append((threading.get_ident(), getattr(local, "n", 0), foreign))
    local.n = getattr(local, "n", 0) + 1
sub = s2.declare_subscriber("t/x", direct(on))
pub = s.declare_publisher("t/x")
time.sleep(0.5)
for _ in range(20):
    pub.put(b"m")
    time.sleep(0.01)
time.sleep(0.2)
print(" ".join(f"{t}:{n}:{int(d)}" for t, n, d in seen))
s.close(); s2.close(); router.close()
"""
)


def _seen(mode):
    env = dict(os.environ, PORT=str(free_port()))
    out = subprocess.run([sys.executable, "-c", _CHILD, mode], env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    return [tuple(int(x) for x in item.split(":")) for item in out.stdout.split()]


def _per_thread(seen):
    """thread ident -> the local counts its callbacks saw, in order."""
    out = {}
    for ident, n, _ in seen:
        out.setdefault(ident, []).append(n)
    return out


def test_the_callback_thread_keeps_its_state():
    seen = _seen("keep")
    assert len(seen) == 20
    assert all(foreign for *_, foreign in seen)  # Zenoh's own threads, not ones Python made
    # one thread state per thread for all its callbacks: the local value counts them
    for counts in _per_thread(seen).values():
        assert counts == list(range(len(counts)))


def test_without_it_each_callback_gets_a_new_state():
    seen = _seen("off")
    assert len(seen) == 20
    assert [n for _, n, _ in seen] == [0] * 20  # a new thread state (and threading.local) per callback
