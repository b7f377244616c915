"""The stack's processes get one Zenoh thread for rx, tx and the API, and Zenoh really runs that way."""

import os
import subprocess
import sys

import pytest

from deploy.zenoh_threads import ENV, ONE_THREAD, zenoh_runtime_env
from tests.conftest import CHILD_ROUTER_AND_TWO_CLIENTS, free_port

# a real router and two client sessions in a child process, which prints its threads' names
_CHILD = (
    CHILD_ROUTER_AND_TWO_CLIENTS
    + """
got = []
sub = s2.declare_subscriber("t/x", lambda smp: got.append(bytes(smp.payload)))
pub = s.declare_publisher("t/x")
time.sleep(0.5)  # the router has the subscription
for _ in range(50):
    pub.put(b"m")
    time.sleep(0.01)
names = sorted({open(f"/proc/self/task/{t}/comm").read().strip().split("-")[0] for t in os.listdir("/proc/self/task")})
print(len(got), " ".join(names))
s.close()
s2.close()
router.close()
"""
)


def _threads(env_value):
    env = {k: v for k, v in os.environ.items() if k != ENV}
    env["PORT"] = str(free_port())
    if env_value is not None:
        env[ENV] = env_value
    out = subprocess.run([sys.executable, "-c", _CHILD], env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    n, *names = out.stdout.split()
    return int(n), set(names)


def test_the_choices():
    assert zenoh_runtime_env("one", {})[0] == ONE_THREAD
    assert zenoh_runtime_env("zenoh", {})[0] is None
    kept = zenoh_runtime_env("one", {ENV: "(app: (worker_threads: 3))"})
    assert kept[0] is None and "(app: (worker_threads: 3))" in kept[1]
    with pytest.raises(ValueError, match="'two' is not one of one, zenoh"):
        zenoh_runtime_env("two", {})


def test_zenoh_runs_rx_and_tx_on_the_app_thread_with_one_thread():
    n_default, default = _threads(None)
    n_one, one = _threads(ONE_THREAD)
    assert {"rx", "tx"} <= default  # Zenoh's own runtimes, as it comes
    assert not {"rx", "tx"} & one  # handed over to the app runtime
    assert n_default == n_one == 50  # every message delivered either way
