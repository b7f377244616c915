"""Finding Python 3.10 for the Unitree SDK environment, and the clear failure when there is none."""

import sys

import pytest

from tests.go2_bridge.unitree_sdk.sdk_venv import NoPython310, find_python310


def test_no_python310_anywhere_fails_clearly(monkeypatch, tmp_path):
    monkeypatch.delenv("TANDEM_UNITREE_PYTHON", raising=False)
    monkeypatch.delenv("PYENV_ROOT", raising=False)
    monkeypatch.setenv("PATH", str(tmp_path))  # no python3.10, no pyenv
    monkeypatch.setenv("HOME", str(tmp_path))  # no ~/.pyenv
    with pytest.raises(NoPython310, match="need Python 3.10.*pyenv install 3.10.*TANDEM_UNITREE_PYTHON"):
        find_python310()


def test_explicit_interpreter_must_be_310(monkeypatch):
    if sys.version_info[:2] == (3, 10):
        pytest.skip("the project's own interpreter is 3.10 here")
    monkeypatch.setenv("TANDEM_UNITREE_PYTHON", sys.executable)
    with pytest.raises(NoPython310, match="not a working Python 3.10"):
        find_python310()


def test_pyenv_versions_are_found_without_a_shim(monkeypatch, tmp_path):
    """A pyenv layout whose 3.10 is not selected (the shim refuses) is still found under versions/."""
    monkeypatch.delenv("TANDEM_UNITREE_PYTHON", raising=False)
    monkeypatch.setenv("PATH", str(tmp_path))
    exe = tmp_path / "versions" / "3.10.99" / "bin" / "python3.10"
    exe.parent.mkdir(parents=True)
    exe.write_text("#!/bin/sh\necho True\n")  # answers the version probe as a 3.10 would
    exe.chmod(0o755)
    monkeypatch.setenv("PYENV_ROOT", str(tmp_path))
    monkeypatch.setenv("HOME", str(tmp_path / "nohome"))
    assert find_python310() == str(exe)
