"""Device models of the master's and the slave's I/O hardware (imports no simulator).

The simulator feeds these numbers and gets numbers back, as the real control software did
through the MultiQ-3 board (§4.2.4):

* :class:`EncoderBank` -- quadrature encoders: motor angles -> counts -> angles (§4.2.5,
  Tables 4.1, 4.2).
* :class:`MotorBank` -- maxon motors: current <-> torque, ratings (§4.2.2, Table 4.2);
  :class:`RmsCurrentMonitor` flags the continuous rating.
* :class:`DriveBank` -- current amplifiers behind the D/A: desired current -> D/A voltage,
  direction and the current delivered (§4.2.3, Appendix B (B.1)-(B.3)).
* :class:`ForceTorqueSensor` -- the slave's wrist sensor: range, noise, bias, tare (§6.2.2).

Motor order everywhere: A1..A7 = [top waist, top shoulder 1, top shoulder 2, bottom waist,
bottom shoulder 1, bottom shoulder 2, roll].  SI units.  Sources and interpretations:
docs/hardware.md.

Every equation runs in a numba kernel of :mod:`twin.hardware.kernels` (``_kernels.py``),
which the classes call on their ``kernel_params`` and ``kernel_state`` arrays and which a
compiled control loop can call on the same arrays; signatures and array layouts are in that
module's docstring and in docs/hardware.md ("Kernels").
"""

from . import _kernels as kernels
from .drives import (
    DAC_BITS,
    DAC_RANGE,
    FIT_1W5,
    FIT_80W,
    FIT_90W,
    MASTER_EQUATIONS,
    DriveBank,
    DriveCommand,
)
from .encoders import (
    MASTER_CALIBRATION_DEG,
    MASTER_CHANNEL,
    MASTER_COUNTS_PER_REV,
    MASTER_PRESET,
    MASTER_SIGN,
    MOTOR_NAMES,
    EncoderBank,
)
from .ft_sensor import (
    FORCE_RANGE,
    FORCE_RESOLUTION,
    TARE_SAMPLES,
    TORQUE_RANGE,
    TORQUE_RESOLUTION,
    ForceTorqueSensor,
    FTReading,
)
from .motors import MASTER_PEAK_CURRENT, MASTER_TYPES, MotorBank, RmsCurrentMonitor

__all__ = [
    "DAC_BITS",
    "DAC_RANGE",
    "DriveBank",
    "DriveCommand",
    "EncoderBank",
    "FIT_1W5",
    "FIT_80W",
    "FIT_90W",
    "FORCE_RANGE",
    "FORCE_RESOLUTION",
    "FTReading",
    "ForceTorqueSensor",
    "MASTER_CALIBRATION_DEG",
    "MASTER_CHANNEL",
    "MASTER_COUNTS_PER_REV",
    "MASTER_EQUATIONS",
    "MASTER_PEAK_CURRENT",
    "MASTER_PRESET",
    "MASTER_SIGN",
    "MASTER_TYPES",
    "MOTOR_NAMES",
    "MotorBank",
    "RmsCurrentMonitor",
    "TARE_SAMPLES",
    "TORQUE_RANGE",
    "TORQUE_RESOLUTION",
    "kernels",
]
