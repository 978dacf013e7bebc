"""Compiled kernels of the device I/O models: the one source of every equation in twin.hardware.

The Python classes (:class:`~twin.hardware.EncoderBank`, :class:`~twin.hardware.DriveBank`,
:class:`~twin.hardware.MotorBank`, :class:`~twin.hardware.RmsCurrentMonitor`,
:class:`~twin.hardware.ForceTorqueSensor`) validate their arguments, allocate the outputs and
call these functions; a compiled control loop calls them directly on the same arrays.  Each
kernel is declared with :func:`twin._jit.njit`: a pure function over preallocated numpy arrays
and scalars, with no Python objects, callable from other numba code.  Under
``NUMBA_DISABLE_JIT=1`` they run as the plain Python they are written in.

Conventions:

* One sample is a 1-D array of ``n`` values in the device's order (motors A1..An, F/T axes
  [Fx, Fy, Fz, Tx, Ty, Tz]).  ``*_rows`` variants take C-contiguous ``(m, n)`` batches and
  apply the one-sample kernel to each row.
* Outputs are written into arrays the caller owns (``out`` arguments, shape of the input).
* A kernel returns an ``int``: ``>= 0`` on success (a count of raised flags where the model has
  flags, else 0), or a negative error code, :data:`ERR_NONFINITE`, :data:`ERR_RANGE`,
  :data:`ERR_NOT_WHOLE` or :data:`ERR_ARGUMENT`.  On an error the outputs are undefined, and
  the device state is left unchanged: state is only written after all of the input is checked.
* A non-finite input has precedence over every other error (the Python wrappers raise the
  same ValueError messages as before the kernels, in the same order).
* The state of a device (encoder offsets, RMS mean squares, F/T tare) lives in a float64 or
  int64 array that the Python object owns (``obj.kernel_state``) and that the kernels mutate
  in place; its constants are an array too (``obj.kernel_params``, read-only).
* Every element read is passed through ``float()``: a no-op when compiled; without the JIT it
  turns numpy scalars into Python floats, which overflow to inf silently, as compiled code does,
  instead of raising the tests' numpy RuntimeWarnings.
* Float operations follow the order of the pre-kernel implementation (commit 563e1c4), so that
  the results are bit for bit the same (tests/golden/hardware_reference.npz).

Kernels (units SI: rad, A, V, N, N m, s):

``encoder_read(params, state, angles, counts) -> status``
    True motor angles (rad, float64 (n,)) -> counter values (int64 (n,)),
    ``floor(angle * k + EDGE_TOLERANCE) + offset``.  ERR_NONFINITE, ERR_RANGE (beyond the
    24-bit counter, +-2**23).
``encoder_decode(params, counts, angles) -> status``
    Counts (int64 or float64 (n,)) -> angles (rad, float64 (n,)), ``(count + 0.5) * s``, the
    centre of the bin.  ERR_NONFINITE, ERR_NOT_WHOLE (float counts only).
``encoder_power_up(params, state, angles) -> status`` /
``encoder_calibrate(params, state, angles) -> status``
    Counters reset to 0 (power-up) or loaded with the presets (calibrate) with the joints at
    ``angles``: offset = -bin or preset - bin; sets the calibrated flag.  ERR_NONFINITE,
    ERR_RANGE.

    ``EncoderBank.kernel_params``: float64 (3, n), rows ENC_K = counts per rad with the
    counting direction (sign * counts_per_rev / 2 pi), ENC_S = rad per count with the direction
    (sign * step), ENC_PRESET = counter preset (Table 4.1).
    ``EncoderBank.kernel_state``: int64 (n + 1,), [0:n] counter offset (counts at the kinematic
    zero's bin), [n] calibrated flag (1 or 0).

``drive_command(params, desired, voltage, code, direction, current, saturated) -> n_saturated``
    Desired signed currents (A, float64 (n,)) -> D/A voltage (V, float64), D/A code (int64),
    DIR line (int64, +-1), delivered signed current (A, float64), saturated (bool): Appendix B
    through the D/A and the drive model.  Returns the number of saturated channels, or
    ERR_NONFINITE.
``drive_ideal_voltage(params, current, voltage) -> status``
    Appendix B's command voltage (V) for ``|current|``, before the D/A; the deadband policy
    applies.  Not quantised, not saturated.
``drive_current_for_voltage(params, voltage, current) -> status``
    The drive model: current magnitude (A), ``max(0, i_start + (V - v_start) / slope)``.

    ``DriveBank.kernel_params``: float64 (11, n), one column per drive, rows
    DRV_I_DEAD (|I| below which 0 V is commanded: i_start under ``"deadband"``, else 0),
    DRV_QA = slope / lsb and DRV_QB = zero-current voltage / lsb + 0.5 (the D/A code before
    rounding is ``|I| * QA + QB``), DRV_GA = lsb / slope and DRV_GB = -zero-current voltage /
    slope (the delivered ``|I| = code * GA + GB``), DRV_LIMIT (current limit, A; inf for none),
    DRV_CODE_MAX (top D/A code), DRV_LSB (V per code), DRV_V_START (V), DRV_I_START (A),
    DRV_SLOPE (V/A).  Drives have no state.

``motor_torque(kt, current, torque) -> status`` /
``motor_current_for_torque(kt, torque, current) -> status``
    ``torque = kt * current`` and ``current = torque / kt`` (N m, A).  ERR_NONFINITE.
    ``MotorBank.kernel_params``: float64 (n,), the torque constants kt (N m/A).

``rms_update(params, ms, current, dt, over) -> n_over``
    Mean square current held for ``dt`` (s): ``ms += (i**2 - ms) * (1 - exp(-dt / tau))``,
    ``over = ms > i_cont**2``.  Returns the number of motors over their rating, ERR_NONFINITE
    (current) or ERR_ARGUMENT (``dt`` not finite and > 0).
``rms_over(params, ms, over) -> n_over``
    The flags alone.

    ``RmsCurrentMonitor.kernel_params``: float64 (2, n), rows RMS_TAU (thermal time constant,
    s), RMS_LIM2 (continuous current squared, A**2).
    ``RmsCurrentMonitor.kernel_state``: float64 (n,), the mean square currents (A**2).

``ft_read(params, state, raw, t, noise, wrench, saturated) -> n_saturated``
    One sample at time ``t`` (s): ``-raw + bias + drift * t + noise_std * noise``, clipped at
    the range (saturated flags), minus the tare offset (float64 (6,) wrench, N and N m; bool
    (6,) saturated); advances an open tare window.  ``noise`` is 6 standard normals drawn by
    the caller (zeros for an ideal sensor).  Returns the number of clipped axes, ERR_NONFINITE
    (raw) or ERR_ARGUMENT (``t`` not finite).
``ft_tare_start(state, n)``, ``ft_tare_add(params, state, mean)``, ``ft_clear_tare(state)``
    Open an ``n``-sample tare window; add ``mean`` (6,) to the offset at once; forget the
    offset.  The last two close an open window.

    ``ForceTorqueSensor.kernel_params``: float64 (5, 6), rows FT_RANGE (N, N m), FT_STD
    (noise standard deviation), FT_BIAS, FT_DRIFT (per s), FT_RES (resolution: readings and
    the tare offset are whole multiples of it; 0 = continuous).
    ``ForceTorqueSensor.kernel_state``: float64 (14,), [FT_OFFSET:FT_OFFSET+6] tare offset,
    [FT_SUM:FT_SUM+6] sum of the window's readings so far, [FT_LEFT] samples left in the
    window (0: none open), [FT_LENGTH] length of the last window opened.
"""

from __future__ import annotations

import math

import numpy as np

from twin._jit import njit

#: Return codes (a kernel returns >= 0 on success).
OK = 0
ERR_NONFINITE = -1  #: an input array holds NaN or infinity
ERR_RANGE = -2  #: an encoder count beyond the 24-bit counter
ERR_NOT_WHOLE = -3  #: a float count that is not a whole number
ERR_ARGUMENT = -4  #: a scalar argument out of its domain (dt, t)

#: The MultiQ-3 counters are 24 bits wide (Linux comedi driver ``multiq3.c``: maxdata
#: 0xffffff, reset value in the middle); a count beyond +-2**23 (2097 turns at 4000 counts/rev)
#: is refused rather than wrapped.
COUNTER_LIMIT = 2**23

#: An angle within this many counts below an edge counts as on it, so that angles that are
#: exact multiples of the step in decimal (Table 4.1's 88.56 deg = 984 steps) land in their
#: own bin despite float rounding (1e-9 count = 1.6e-12 rad at 4000 counts/rev).
EDGE_TOLERANCE = 1e-9

# Beyond this many counts a float bin is out of the counter range whatever the offset; the
# guard keeps math.floor's conversion to int64 defined (|offset| <= 2**24).
_BIN_GUARD = 2.0**62

# rows of EncoderBank.kernel_params
ENC_K, ENC_S, ENC_PRESET = 0, 1, 2
# rows of DriveBank.kernel_params
(DRV_I_DEAD, DRV_QA, DRV_QB, DRV_GA, DRV_GB, DRV_LIMIT, DRV_CODE_MAX, DRV_LSB, DRV_V_START,
 DRV_I_START, DRV_SLOPE) = range(11)
DRV_ROWS = 11
# rows of RmsCurrentMonitor.kernel_params
RMS_TAU, RMS_LIM2 = 0, 1
# rows of ForceTorqueSensor.kernel_params, and slots of its kernel_state
FT_RANGE, FT_STD, FT_BIAS, FT_DRIFT, FT_RES = 0, 1, 2, 3, 4
FT_OFFSET, FT_SUM, FT_LEFT, FT_LENGTH = 0, 6, 12, 13
FT_STATE_SIZE = 14


# -- encoders (§4.2.5) ----------------------------------------------------------------------


@njit
def _encoder_bins_check(params, angles) -> int:
    """Status of ``floor(angle * k + tol)`` as counter bins in [-2**23, 2**23)."""
    status = OK
    for j in range(angles.shape[0]):
        x = float(angles[j])
        if not math.isfinite(x):
            return ERR_NONFINITE
        v = x * float(params[ENC_K, j]) + EDGE_TOLERANCE
        if not abs(v) < _BIN_GUARD:
            status = ERR_RANGE
            continue
        b = math.floor(v)
        if b >= COUNTER_LIMIT or b < -COUNTER_LIMIT:
            status = ERR_RANGE
    return status


@njit
def encoder_read(params, state, angles, counts) -> int:
    """Counter values (int64 (n,)) of the true motor angles (rad, (n,)); see the module doc."""
    status = OK
    for j in range(angles.shape[0]):
        x = float(angles[j])
        if not math.isfinite(x):
            return ERR_NONFINITE
        # an edge counter: the bin the angle is in, in the counting direction
        v = x * float(params[ENC_K, j]) + EDGE_TOLERANCE
        if not abs(v) < _BIN_GUARD:
            status = ERR_RANGE
            continue
        c = math.floor(v) + state[j]
        if c >= COUNTER_LIMIT or c < -COUNTER_LIMIT:
            status = ERR_RANGE
        counts[j] = c
    return status


@njit
def encoder_decode(params, counts, angles) -> int:
    """Angles (rad, (n,)) at the centre of the counted bins (counts int64 or float64 (n,))."""
    status = OK
    for j in range(counts.shape[0]):
        v = float(counts[j])
        if not math.isfinite(v):
            return ERR_NONFINITE
        if np.floor(v) != v:
            status = ERR_NOT_WHOLE
        angles[j] = (v + 0.5) * float(params[ENC_S, j])
    return status


@njit
def encoder_power_up(params, state, angles) -> int:
    """Reset the counters to 0 with the joints at ``angles`` (rad): offset = -bin."""
    status = _encoder_bins_check(params, angles)
    if status < 0:
        return status
    n = angles.shape[0]
    for j in range(n):
        state[j] = -math.floor(float(angles[j]) * float(params[ENC_K, j]) + EDGE_TOLERANCE)
    state[n] = 0
    return OK


@njit
def encoder_calibrate(params, state, angles) -> int:
    """Load the presets with the joints at ``angles`` (rad): offset = preset - bin."""
    status = _encoder_bins_check(params, angles)
    if status < 0:
        return status
    n = angles.shape[0]
    for j in range(n):
        b = math.floor(float(angles[j]) * float(params[ENC_K, j]) + EDGE_TOLERANCE)
        state[j] = int(params[ENC_PRESET, j]) - b
    state[n] = 1
    return OK


@njit
def encoder_read_rows(params, state, angles, counts) -> int:
    """:func:`encoder_read` on each row of ``(m, n)`` angles into ``(m, n)`` counts."""
    status = OK
    for r in range(angles.shape[0]):
        s = encoder_read(params, state, angles[r], counts[r])
        if s == ERR_NONFINITE:
            return s
        if s < 0:
            status = s
    return status


@njit
def encoder_decode_rows(params, counts, angles) -> int:
    """:func:`encoder_decode` on each row of ``(m, n)`` counts into ``(m, n)`` angles."""
    status = OK
    for r in range(counts.shape[0]):
        s = encoder_decode(params, counts[r], angles[r])
        if s == ERR_NONFINITE:
            return s
        if s < 0:
            status = s
    return status


# -- drives (§4.2.3, §4.2.4, Appendix B) ----------------------------------------------------


@njit
def drive_command(params, desired, voltage, code, direction, current, saturated) -> int:
    """D/A voltage, code, DIR line, delivered current and saturation of desired currents."""
    n = desired.shape[0]
    for j in range(n):
        if not math.isfinite(float(desired[j])):
            return ERR_NONFINITE
    n_sat = 0
    for j in range(n):
        x = float(desired[j])
        # the magnitude goes to the D/A, the sign to the DIR line (+1 for zero)
        if x < 0.0:
            d = -1
            m = -x
        else:
            d = 1
            m = x
        # code before rounding: (B.1)-(B.3) over the LSB, plus 0.5 to round to nearest
        if m < float(params[DRV_I_DEAD, j]):
            q = 0.5
        else:
            q = m * float(params[DRV_QA, j]) + float(params[DRV_QB, j])
        code_max = float(params[DRV_CODE_MAX, j])
        if q < code_max + 1.0:
            c = math.floor(q)
            s = False
        else:
            c = int(code_max)
            s = True
        # the drive: the inverted fit at the quantised voltage, within the current limit
        m = c * float(params[DRV_GA, j]) + float(params[DRV_GB, j])
        limit = float(params[DRV_LIMIT, j])
        if m > limit:
            m = limit
            s = True
        code[j] = c
        direction[j] = d
        voltage[j] = c * float(params[DRV_LSB, j])
        current[j] = d * m if m > 0.0 else 0.0
        saturated[j] = s
        if s:
            n_sat += 1
    return n_sat


@njit
def drive_ideal_voltage(params, current, voltage) -> int:
    """Appendix B's voltage (V) for ``|current|`` (A), before the D/A (deadband applied)."""
    for j in range(current.shape[0]):
        x = float(current[j])
        if not math.isfinite(x):
            return ERR_NONFINITE
        mag = abs(x)
        if mag < float(params[DRV_I_DEAD, j]):
            voltage[j] = 0.0
        else:
            voltage[j] = (float(params[DRV_V_START, j])
                          + (mag - float(params[DRV_I_START, j])) * float(params[DRV_SLOPE, j]))
    return OK


@njit
def drive_current_for_voltage(params, voltage, current) -> int:
    """The drive model: current magnitude (A) for a command voltage (V)."""
    for j in range(voltage.shape[0]):
        v = float(voltage[j])
        if not math.isfinite(v):
            return ERR_NONFINITE
        i = float(params[DRV_I_START, j]) + (v - float(params[DRV_V_START, j])) / float(
            params[DRV_SLOPE, j])
        # no current below the line's zero-current voltage
        if i < 0.0:
            i = 0.0
        current[j] = i
    return OK


@njit
def drive_command_rows(params, desired, voltage, code, direction, current, saturated) -> int:
    """:func:`drive_command` on each row of ``(m, n)`` arrays; the total saturated count."""
    total = 0
    for r in range(desired.shape[0]):
        s = drive_command(params, desired[r], voltage[r], code[r], direction[r], current[r],
                          saturated[r])
        if s < 0:
            return s
        total += s
    return total


@njit
def drive_ideal_voltage_rows(params, current, voltage) -> int:
    """:func:`drive_ideal_voltage` on each row of ``(m, n)`` arrays."""
    for r in range(current.shape[0]):
        s = drive_ideal_voltage(params, current[r], voltage[r])
        if s < 0:
            return s
    return OK


@njit
def drive_current_for_voltage_rows(params, voltage, current) -> int:
    """:func:`drive_current_for_voltage` on each row of ``(m, n)`` arrays."""
    for r in range(voltage.shape[0]):
        s = drive_current_for_voltage(params, voltage[r], current[r])
        if s < 0:
            return s
    return OK


# -- motors (§4.2.2, Table 4.2) -------------------------------------------------------------


@njit
def motor_torque(kt, current, torque) -> int:
    """Motor torques (N m) of armature currents (A): ``kt * current``."""
    for j in range(current.shape[0]):
        x = float(current[j])
        if not math.isfinite(x):
            return ERR_NONFINITE
        torque[j] = float(kt[j]) * x
    return OK


@njit
def motor_current_for_torque(kt, torque, current) -> int:
    """Armature currents (A) producing ``torque`` (N m): ``torque / kt``."""
    for j in range(torque.shape[0]):
        x = float(torque[j])
        if not math.isfinite(x):
            return ERR_NONFINITE
        current[j] = x / float(kt[j])
    return OK


@njit
def motor_torque_rows(kt, current, torque) -> int:
    """:func:`motor_torque` on each row of ``(m, n)`` arrays."""
    for r in range(current.shape[0]):
        s = motor_torque(kt, current[r], torque[r])
        if s < 0:
            return s
    return OK


@njit
def motor_current_for_torque_rows(kt, torque, current) -> int:
    """:func:`motor_current_for_torque` on each row of ``(m, n)`` arrays."""
    for r in range(torque.shape[0]):
        s = motor_current_for_torque(kt, torque[r], current[r])
        if s < 0:
            return s
    return OK


@njit
def rms_over(params, ms, over) -> int:
    """Whether each mean square current exceeds the continuous rating; how many do."""
    n_over = 0
    for j in range(ms.shape[0]):
        o = float(ms[j]) > float(params[RMS_LIM2, j])
        over[j] = o
        if o:
            n_over += 1
    return n_over


@njit
def rms_update(params, ms, current, dt, over) -> int:
    """Account for ``current`` (A) held for ``dt`` (s) in the mean squares ``ms`` (A**2)."""
    n = current.shape[0]
    for j in range(n):
        if not math.isfinite(float(current[j])):
            return ERR_NONFINITE
    if not (dt > 0.0 and math.isfinite(dt)):
        return ERR_ARGUMENT
    for j in range(n):
        x = float(current[j])
        m = float(ms[j])
        # first-order low-pass, exact for a current held over the step
        a = -math.expm1(-dt / float(params[RMS_TAU, j]))
        ms[j] = m + (x * x - m) * a
    return rms_over(params, ms, over)


# -- the wrist F/T sensor (§6.2.2) ----------------------------------------------------------


@njit
def ft_read(params, state, raw, t, noise, wrench, saturated) -> int:
    """One sample of the sensor for the simulator's ``raw`` wrench at ``t``; see the module doc."""
    for j in range(6):
        if not math.isfinite(float(raw[j])):
            return ERR_NONFINITE
    if not math.isfinite(t):
        return ERR_ARGUMENT
    taring = state[FT_LEFT] > 0.0
    n_sat = 0
    for j in range(6):
        # the sensor feels the load the tool applies: the negated simulator wrench
        v = (-float(raw[j]) + float(params[FT_BIAS, j]) + float(params[FT_DRIFT, j]) * t
             + float(params[FT_STD, j]) * float(noise[j]))
        r = float(params[FT_RANGE, j])
        # the transducer saturates on its total load, before the tare
        if v > r:
            v = r
            saturated[j] = True
            n_sat += 1
        elif v < -r:
            v = -r
            saturated[j] = True
            n_sat += 1
        else:
            saturated[j] = False
        v = _ft_quantise(v, float(params[FT_RES, j]))  # the converter's whole counts
        wrench[j] = v - float(state[FT_OFFSET + j])
        if taring:
            state[FT_SUM + j] = float(state[FT_SUM + j]) + v
    if taring:
        # the window's samples keep the old offset; the new one applies from the next read
        state[FT_LEFT] = float(state[FT_LEFT]) - 1.0
        if state[FT_LEFT] == 0.0:
            length = float(state[FT_LENGTH])
            for j in range(6):
                state[FT_OFFSET + j] = _ft_quantise(float(state[FT_SUM + j]) / length,
                                                    float(params[FT_RES, j]))
    return n_sat


@njit
def _ft_quantise(v, res):
    """``v`` to the nearest whole multiple of ``res`` (ties upward); ``res`` = 0: ``v``.  A
    tare offset in whole counts keeps tared readings whole counts, as a sensor that tares in
    its own counts does."""
    if res > 0.0:
        return math.floor(v / res + 0.5) * res
    return v


@njit
def ft_tare_start(state, n) -> int:
    """Open a tare window over the next ``n`` (>= 1) readings."""
    if not n >= 1:
        return ERR_ARGUMENT
    state[FT_LEFT] = n
    state[FT_LENGTH] = n
    for j in range(6):
        state[FT_SUM + j] = 0.0
    return OK


@njit
def ft_tare_add(params, state, mean) -> int:
    """Add ``mean`` (6,) to the tare offset at once (to whole counts); close an open window."""
    for j in range(6):
        if not math.isfinite(float(mean[j])):
            return ERR_NONFINITE
    for j in range(6):
        state[FT_OFFSET + j] = _ft_quantise(float(state[FT_OFFSET + j]) + float(mean[j]),
                                            float(params[FT_RES, j]))
    state[FT_LEFT] = 0.0
    return OK


@njit
def ft_clear_tare(state) -> int:
    """Forget the tare offset and any open window."""
    for j in range(6):
        state[FT_OFFSET + j] = 0.0
    state[FT_LEFT] = 0.0
    return OK
