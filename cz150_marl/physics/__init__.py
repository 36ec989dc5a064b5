"""Batched, pure physics core of the CZ-150 (torch; any float dtype, any device).

Modules in data-flow order: :mod:`.state` (layout), :mod:`.atmosphere`, :mod:`.airdata`,
:mod:`.aerodynamics`, :mod:`.rigid_body`, :mod:`.actuators`, :mod:`.dynamics` (derivative + RK4).
"""

from cz150_marl.physics.actuators import (
    actuator_rates,
    clip_command,
    command_limits,
    command_to_pwm,
    pwm_to_command,
)
from cz150_marl.physics.airdata import air_data, body_to_ned, euler_rates, ned_to_body
from cz150_marl.physics.atmosphere import air_density
from cz150_marl.physics.dynamics import (
    loads,
    relative_velocity,
    rk4_step,
    specific_force,
    state_derivative,
)

__all__ = [
    "actuator_rates",
    "air_data",
    "air_density",
    "body_to_ned",
    "clip_command",
    "command_limits",
    "command_to_pwm",
    "euler_rates",
    "loads",
    "ned_to_body",
    "pwm_to_command",
    "relative_velocity",
    "rk4_step",
    "specific_force",
    "state_derivative",
]
