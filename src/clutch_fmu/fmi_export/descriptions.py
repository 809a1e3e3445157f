"""What the Python and the C FMUs say about the same quantity: one description per quantity, whatever
the variable is called and in which unit each FMU gives it (ClutchActuator's `load_force` and
ClutchActuatorC's `load_force_N` are the same load; PIDController's `derivative_filter_time` and
PIDControllerC's `t_filter` the same time constant). The interfaces (`python_fmus/*_slave.py`,
`c_fmus/*_c.py`) take their texts from here and add only what differs in their FMU.
"""

from __future__ import annotations

# the actuator plant (ClutchActuator, ClutchActuatorC), by quantity
LOAD_FORCE = ("external axial load on the release bearing; positive pushes towards smaller positions, "
              "like the spring")
POSITION = "clutch actuator position x1 (0 = engaged end, grows when releasing)"
SPEED = "actuator speed x2"
CURRENT = "armature current x3"
SPRING_FORCE = "diaphragm spring load Fs(x1), pushing towards smaller positions"
STOP_FORCE = ("force of the end stops on the actuator, positive towards larger positions: while resting "
              "on a stop it balances the driving force, else 0")

# the PID baseline (PIDController, PIDControllerC), by quantity
PID_KP = "proportional gain, duty per metre (paper: 70000 %/m)"
PID_KI = "integral gain, duty per metre-second"
PID_KD = "derivative gain, duty per metre/second"
DERIVATIVE_FILTER_TIME = "time constant of the low-pass on the derivative"
ANTI_WINDUP_TIME = "tracking time of the back-calculation anti-windup"  # the triple-step law's too


def plant_parameter(description: str, symbol: str) -> str:
    """A plant parameter of `plant.parameters.PLANT_SCHEMA`: `mass of the moving parts (m)`."""
    return f"{description} ({symbol})"
