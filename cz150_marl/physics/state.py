"""Layout of the 16-value aircraft state and of the 4-value command.

The state is described in docs/modelling.md, "Aircraft model".

State ``x`` (..., 16), NED inertial frame, body axes x forward, y right, z down:

====  =======  =============================================  ======
idx   name     meaning                                        unit
====  =======  =============================================  ======
0-2   x y z    position in NED (z down, altitude h = -z)      m
3-5   u v w    inertial velocity in body axes                 m/s
6-8   phi..    Euler angles roll, pitch, yaw (3-2-1)          rad
9-11  p q r    body angular rates                             rad/s
12-14 dE dA dR actuator deflections (elevator, aileron, rudder) rad
15    dT       motor speed                                    rev/s
====  =======  =============================================  ======

Command ``delta_cmd`` (..., 4): [dE, dA, dR] in rad and dT in rev/s (channel order E, A, R, T).
"""

from __future__ import annotations

STATE_DIM = 16
COMMAND_DIM = 4
DELTA_C_DIM = 6

POS = slice(0, 3)
VEL = slice(3, 6)
EULER = slice(6, 9)
RATES = slice(9, 12)
ACT = slice(12, 16)
ROLL_PITCH = slice(6, 8)
PSI = 8

STATE_NAMES = (
    "x", "y", "z", "u", "v", "w", "phi", "theta", "psi", "p", "q", "r", "dE", "dA", "dR", "dT",
)
STATE_UNITS = (
    "m", "m", "m", "m/s", "m/s", "m/s", "rad", "rad", "rad", "rad/s", "rad/s", "rad/s",
    "rad", "rad", "rad", "rev/s",
)
COMMAND_NAMES = ("dE_cmd", "dA_cmd", "dR_cmd", "dT_cmd")
COMMAND_UNITS = ("rad", "rad", "rad", "rev/s")
DELTA_C_NAMES = ("dCX", "dCY", "dCZ", "dCL", "dCM", "dCN")
