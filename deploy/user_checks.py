"""What ``tandem`` checks before it starts anything: a user's mistake is named at once, with what
to do, and ends the command with a non-zero code (never a traceback, never a wait)."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable

from shared_msgs.errors import TandemError

__all__ = ["UserError", "check_up", "check_display", "check_keyboard"]

HUMAN_OPERATORS = ("keyboard", "joystick")


class UserError(TandemError):
    """A command line that cannot work: the message says what is wrong and what to do."""


def check_display(env: dict[str, str] | None = None) -> None:
    """--viewer needs a display (X11 or Wayland)."""
    e = os.environ if env is None else env
    if not (e.get("DISPLAY") or e.get("WAYLAND_DISPLAY")):
        raise UserError(
            "--viewer needs a display, and neither DISPLAY nor WAYLAND_DISPLAY is set (an ssh session or a "
            "headless machine?): drop --viewer, log in with 'ssh -X', or run under 'xvfb-run tandem up ...'"
        )


def check_keyboard() -> None:
    if not sys.stdin.isatty():
        raise UserError(
            "--operator keyboard reads the keys from a terminal, and stdin is not one (piped or in the "
            "background?): run tandem up in a terminal, or use --operator sim / joystick"
        )


def check_up(a: argparse.Namespace, say: Callable[[str], None]) -> None:
    """Check ``tandem up``'s arguments; ``say`` the notes (e.g. the implied pacing) as they come.

    Sets ``a.realtime`` for a person at the keyboard or joystick unless ``--lockstep``.
    """
    from services.teleop.core import TeleopError
    from services.teleop.node import check_joystick, load_joystick_map

    teleop_here = a.profile in ("sim", "workstation")  # teleop's host is the workstation
    sim_here = a.profile in ("sim", "robot")
    if a.viewer and sim_here:
        check_display()
    if a.operator in HUMAN_OPERATORS:
        if a.lockstep:
            say(f"--operator {a.operator} with --lockstep: the stack runs at the simulation's pace, not yours")
        elif not a.realtime and a.profile == "sim":
            a.realtime = True
            say(f"--operator {a.operator}: paced by the wall clock (a person drives); --lockstep keeps lockstep")
        if teleop_here:
            try:
                if a.operator == "joystick":
                    load_joystick_map(a.joystick_map)
                    check_joystick(a.device)
            except TeleopError as exc:
                raise UserError(str(exc)) from None
            if a.operator == "keyboard":
                check_keyboard()
    elif a.lockstep and a.realtime:
        raise UserError("--lockstep and --realtime contradict each other: choose one")
    if a.lockstep:
        a.realtime = False
