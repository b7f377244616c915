"""The ROS 2 operator: /cmd_vel and /joy held to teleop's deadman and staleness rules (pure).

* ``/joy`` (sensor_msgs/Joy) goes through teleop's own joystick logic
  (:func:`services.teleop.core.joystick_command` on a :class:`JoystickState`): the deadman
  button must be held or the command is zero, the e-stop button latches until the reset
  button, the dead zone and the scaling to the planner's box are teleop's.
* ``/cmd_vel`` (geometry_msgs/Twist) has no deadman button: as with teleop's keyboard
  (:class:`services.teleop.core.KeyboardState`), the deadman is held while commands keep
  coming, for ``hold_s`` after the last one; ROS drivers (teleop_twist_joy, teleop_twist_keyboard
  with a repeat rate, ``ros2 topic pub -r``) publish repeatedly while commanding.
* Staleness: an input older than ``hold_s`` (by the time it was taken from DDS) counts as
  none: the operator lets go (deadman released, zero command). A fresh Joy wins over a fresh
  Twist (it carries the deadman and the e-stop); a latched e-stop is reported whatever else.

Times are seconds of the wall clock the node supplies (a ROS node publishes in wall time,
whatever the stack's pacing): a sample's time is the earlier of its DDS source timestamp and
the time the bridge took it, so a sample taken late (a starved release) counts as old as it
is, and the writer's clock running ahead cannot make a sample younger than its arrival.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from services.teleop.core import JoystickMapping, JoystickState, joystick_command

__all__ = ["RosOperator", "ROS_JOY_MAPPING", "OperatorCommand"]

# teleop's DualShock 4 layout (the Linux joystick API's numbers: left stick vertical axes[1], right
# stick horizontal axes[3], L1 buttons[4], Circle buttons[1], Options buttons[9]) with ROS's signs
# (stick up and stick left +1, as the ROS 2 ``joy_node`` reports them). Other pads and drivers
# number differently: the node's --joy-* options set the mapping (check with ``ros2 topic echo /joy``)
ROS_JOY_MAPPING = JoystickMapping(
    axis_v=1, axis_omega=3, invert_v=False, invert_omega=False, button_deadman=4, button_estop=1, button_reset=9
)

OperatorCommand = tuple[float, float, bool, bool, str]  # v [m/s], omega [rad/s], deadman, estop, device


@dataclass
class RosOperator:
    v_max: float = 0.4  # [m/s] the planner's box
    omega_max: float = 0.8  # [rad/s]
    hold_s: float = 0.5  # an input older than this is none [s]
    mapping: JoystickMapping = ROS_JOY_MAPPING
    joy: JoystickState = field(default_factory=JoystickState)
    _twist: tuple[float, float] = (0.0, 0.0)
    _twist_t: float = -1e18
    _joy_t: float = -1e18

    def on_twist(self, v: float, omega: float, t: float) -> None:
        """A checked Twist (see :func:`.convert.twist_to_command`) taken at time t [s]."""
        self._twist = (v, omega)
        self._twist_t = t

    def on_joy(self, axes: list[float], buttons: list[bool], t: float) -> None:
        """A checked Joy (see :func:`.convert.joy_to_state`) taken at time t [s]: the full device state."""
        st = self.joy
        st.axes = dict(enumerate(axes))
        st.buttons = dict(enumerate(buttons))
        for i, b in enumerate(buttons):
            if b and i == self.mapping.button_estop:
                st.estop_latched = True
            if b and i == self.mapping.button_reset:
                st.estop_latched = False
        self._joy_t = t

    def drop_twist(self) -> None:
        """A refused Twist: the previous one no longer counts (the deadman is released at once)."""
        self._twist = (0.0, 0.0)
        self._twist_t = -1e18

    def drop_joy(self) -> None:
        """A refused Joy: the previous state no longer counts (a latched e-stop stays latched)."""
        self._joy_t = -1e18

    def command(self, t: float) -> OperatorCommand:
        """(v, omega, deadman, estop, device) at time t [s]."""
        estop = self.joy.estop_latched
        if t - self._joy_t <= self.hold_s:
            v, w, deadman, estop = joystick_command(self.joy, self.mapping, self.v_max, self.omega_max)
            if estop:
                return 0.0, 0.0, False, True, "ros2:joy"
            return v, w, deadman, False, "ros2:joy"
        if estop:
            return 0.0, 0.0, False, True, "ros2:joy"
        if t - self._twist_t <= self.hold_s:
            return self._twist[0], self._twist[1], True, False, "ros2:cmd_vel"
        return 0.0, 0.0, False, False, "ros2"
