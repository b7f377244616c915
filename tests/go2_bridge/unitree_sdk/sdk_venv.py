"""The second virtual environment: Unitree's Python SDK with the DDS the Go2 speaks.

``unitree-sdk2`` 1.0.1 (package ``unitree_sdk2py``) pins ``cyclonedds==0.10.2``, which has
wheels for CPython up to 3.10 only; the project runs a newer cyclonedds. So the interop
tests run Unitree's code in its own interpreter: a Python 3.10 virtual environment created
here, in the repository's ignored directory ``.venv-unitree``, and reused when its stamp
says it holds exactly these requirements. The SDK is installed without its other declared
requirements (numpy, opencv-python: ~130 MB), which none of the modules used here (``core``,
``idl``, ``rpc``, ``utils.crc``) imports; cyclonedds comes with its own dependencies.

Python 3.10 is found the way a user would find it: ``$TANDEM_UNITREE_PYTHON`` if set, else
``python3.10`` on ``PATH`` (if it runs: a pyenv shim for a version that is not selected does
not), else pyenv's installed 3.10 versions (``pyenv root``, or ``~/.pyenv``). If none exists,
:class:`NoPython310` says what to install.

    python -m tests.go2_bridge.unitree_sdk.sdk_venv   # creates it if needed, prints its python
"""

from __future__ import annotations

import fcntl
import hashlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

__all__ = ["REQUIREMENTS", "VENV_DIR", "NoPython310", "find_python310", "ensure_sdk_venv"]

REPO = Path(__file__).resolve().parents[3]
VENV_DIR = REPO / ".venv-unitree"
# the SDK, the cyclonedds it pins, and cyclonedds' own dependencies, resolved once and pinned
# (installed with --no-deps in one pip call: reproducible, and few index round trips)
REQUIREMENTS = (
    "unitree-sdk2==1.0.1",
    "cyclonedds==0.10.2",
    "rich-click==1.9.9",
    "click==8.5.1",
    "rich==15.0.0",
    "markdown-it-py==4.3.0",
    "mdurl==0.1.2",
    "Pygments==2.21.0",
    "typing_extensions==4.16.0",
)


class NoPython310(RuntimeError):
    """No Python 3.10 interpreter on this machine (the Unitree SDK's cyclonedds 0.10.2 needs it)."""


def _is_310(exe: str) -> bool:
    try:
        r = subprocess.run(
            [exe, "-c", "import sys; print(sys.version_info[:2] == (3, 10))"],
            capture_output=True,
            text=True,
            timeout=30,
        )
    except (OSError, subprocess.TimeoutExpired):
        return False
    return r.returncode == 0 and r.stdout.strip() == "True"


def _pyenv_candidates() -> list[str]:
    roots = []
    pyenv = shutil.which("pyenv")
    if pyenv:
        r = subprocess.run([pyenv, "root"], capture_output=True, text=True)
        if r.returncode == 0 and r.stdout.strip():
            roots.append(Path(r.stdout.strip()))
    if os.environ.get("PYENV_ROOT"):
        roots.append(Path(os.environ["PYENV_ROOT"]))
    roots.append(Path.home() / ".pyenv")
    out = []
    for root in roots:
        for d in sorted((root / "versions").glob("3.10*"), reverse=True):
            exe = d / "bin" / "python3.10"
            if exe.is_file():
                out.append(str(exe))
    return out


def find_python310() -> str:
    """Path of a working Python 3.10 interpreter, or :class:`NoPython310`."""
    tried = []
    env_py = os.environ.get("TANDEM_UNITREE_PYTHON")
    if env_py:
        if _is_310(env_py):
            return env_py
        raise NoPython310(f"TANDEM_UNITREE_PYTHON={env_py!r} is not a working Python 3.10 interpreter")
    on_path = shutil.which("python3.10")
    if on_path:
        tried.append(on_path)
        if _is_310(on_path):
            return on_path
    for exe in _pyenv_candidates():
        tried.append(exe)
        if _is_310(exe):
            return exe
    raise NoPython310(
        "the Unitree SDK interop tests need Python 3.10 (unitree-sdk2 1.0.1 pins cyclonedds 0.10.2, "
        "which has no wheels for newer Pythons); tried: "
        + (", ".join(tried) or "python3.10 on PATH, pyenv")
        + ". Install it (e.g. `pyenv install 3.10` or `apt-get install python3.10-venv`) "
        "or set TANDEM_UNITREE_PYTHON to its path."
    )


def _stamp() -> str:
    return hashlib.sha256("\n".join((*REQUIREMENTS, "--no-deps")).encode()).hexdigest()


def ensure_sdk_venv(venv: Path = VENV_DIR) -> Path:
    """The SDK environment's python, creating or repairing the environment if needed (locked)."""
    py = venv / "bin" / "python"
    stamp = venv / ".tandem-installed"
    venv.parent.mkdir(parents=True, exist_ok=True)
    with open(venv.parent / ".venv-unitree.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # concurrent test sessions wait for one install
        if py.exists() and stamp.exists() and stamp.read_text().strip() == _stamp():
            return py
        base = find_python310()
        if venv.exists():
            shutil.rmtree(venv)
        print(f"[unitree-sdk] creating {venv} with {base}", file=sys.stderr)
        subprocess.run([base, "-m", "venv", str(venv)], check=True)
        cmd = [str(py), "-m", "pip", "install", "-q", "--disable-pip-version-check", "--no-deps", *REQUIREMENTS]
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0:
            raise RuntimeError(f"pip install {' '.join(REQUIREMENTS)} into {venv} failed:\n{r.stdout}\n{r.stderr}")
        stamp.write_text(_stamp() + "\n")
        return py


if __name__ == "__main__":
    print(ensure_sdk_venv())
