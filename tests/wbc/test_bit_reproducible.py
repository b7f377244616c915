"""The WBC's commands are a function of its inputs alone, not of the process's memory history.

Each case runs the controller in a fresh process that first allocates a different amount of
unrelated memory (and has another hash seed); the torques of 50 ticks must agree to the bit.
With proxsuite's vectorised builds they did not (two outcomes in ten processes): see
services/common/proxqp.py.
"""

from __future__ import annotations

import subprocess
import sys

from tests.conftest import REPO, env

SCRIPT = r"""
import hashlib, random, sys
random.seed(int(sys.argv[1]))
junk = [bytearray(random.randint(1, 3000)) for _ in range(random.randint(0, 300))]
import numpy as np
junk2 = [np.empty(random.randint(1, 400)) for _ in range(random.randint(0, 50))]
from services.go2_model import home_q_pin
from services.srb_mpc.core.factory import make_planner
from services.go2_model import load_pinocchio_model, foot_positions
from services.wbc.core.factory import make_wbc
from services.srb_mpc.core.planner import BaseEstimate
planner, wbc = make_planner(), make_wbc()
model, feet_names = load_pinocchio_model()
data = model.createData()
ids = [model.getFrameId(f) for f in feet_names]
q = home_q_pin(0.27)
v = np.zeros(18)
v[0] = 0.05
h = hashlib.sha256()
plan = None
for k in range(50):
    t = 0.002 * k
    if k % 8 == 0:
        quat = np.array([q[6], q[3], q[4], q[5]])
        est = BaseEstimate(position=q[0:3].copy(), quat=quat, lin_vel=v[0:3].copy(), ang_vel=v[3:6].copy())
        plan = planner.step(t, est, foot_positions(model, data, q, ids), 0.3, 0.0, 0.0 if k == 0 else 0.016)
        h.update(plan.solution.u.tobytes())
    cmd = wbc.compute(t, q, v, plan)
    h.update(cmd.tau.tobytes() + cmd.q.tobytes())
print(h.hexdigest())
"""


def test_wbc_and_srb_commands_do_not_depend_on_memory_layout():
    outs = set()
    for seed in range(6):
        e = env()
        e["PYTHONHASHSEED"] = str(seed)
        r = subprocess.run(
            [sys.executable, "-c", SCRIPT, str(seed)], cwd=REPO, env=e, capture_output=True, text=True, timeout=300
        )
        assert r.returncode == 0, r.stderr[-2000:]
        outs.add(r.stdout.strip().splitlines()[-1])
    assert len(outs) == 1, outs
