"""The compiled tick: sense -> control -> guard -> actuate -> record, between MuJoCo's
``mj_step1`` and ``mj_step2``, for whole blocks of ticks without returning to Python.

:func:`run_blocks` runs ``n`` ticks, in blocks.  Each tick is five functions with one job
each, passing one record of the tick (``tk``: readings, commands, flags) from one to the next:

1. ``mj_step1`` brings positions, velocities and constraints up to date (time ``t``).
2. :func:`sense`: what the real controllers read: master encoder counts, slave joint
   encoder angles, the F/T sensor (from the previous step's constraint forces: one tick
   old, as a sampled sensor is).
3. :func:`control`: both controllers on those readings only (the master's pose estimate
   and force rendering, the map, the slave's IK/select/speed limit/PD with gravity
   feed-forward), timed on the wall clock.
4. :func:`guard`: the watchdog; a missed or non-finite tick zeroes the master torques and
   holds the slave (its torques of this tick, computed once, or zero if not finite).
5. :func:`actuate`: master currents through the drive model, ``Kt * I`` into the motors,
   slave torques, the operator's grip and any push, into ``ctrl``/``xfrc_applied``.
6. :func:`record`: the tick's row (``twin.log.ticks.TELEOP_LAYOUT``), every value the state
   of time ``t``; ``mj_step2`` integrates, then new MuJoCo warnings become events.

Every equation is a kernel of its own module (twin.hardware, twin.controllers,
twin.kinematics, twin.sim.operator, twin.sim.gravity); this module only sequences them.
:func:`tick_open` and :func:`tick_close` run the same steps as two halves of one tick, for
a controller of the user's own called from Python between them (twin.controllers.interface).
The argument groups (tuples of arrays) are built once by :class:`twin.teleop.loop.TeleopLoop`,
which documents them; the integer and float slots of the loop state are named below.
"""

from __future__ import annotations

import math

import numpy as np

from twin._jit import njit
from twin.controllers.mapping import map_pose, map_wrench
from twin.controllers.master import master_estimate, master_render
from twin.controllers.slave import slave_set_target, slave_torques
from twin.hardware._kernels import (
    FT_LEFT,
    FT_LENGTH,
    drive_command,
    encoder_decode,
    encoder_read,
    ft_read,
    ft_tare_start,
    motor_torque,
    rms_update,
)
from twin.kinematics._crs_kernels import crs_forward
from twin.kinematics._mat3 import mat3_mul, mat3_mul_at, mat3_vec, mat3t_vec, mat_view, pose_copy
from twin.log._kernels import hand_over
from twin.log.ticks import TELEOP_LAYOUT as _L
from twin.network._kernels import NS_AGE, NS_ARR, NS_DISS, NS_E, NS_FM, NS_FS, NS_XM, NS_XS
from twin.network.sides import (
    master_port,
    master_send,
    master_twist,
    slave_given,
    slave_port,
    slave_sense,
)
from twin.sim._mjc import F_CLOCK, F_MAT2QUAT, F_STEP1, F_STEP2, ccall, ccall_i64, cycles
from twin.sim.gravity import master_gravity, slave_gravity
from twin.sim.operator import operator_apply

from .safety import watchdog_check

# -- slots of the loop state ``ls`` (float64) ---------------------------------------------------
(LS_TICK, LS_VIOLATION_MAX, LS_SATURATED_TICKS, LS_UNREACHABLE_TICKS, LS_REJECTED,
 LS_MJ_WARNINGS, LS_SPEED_EVENTS, LS_TARED, LS_FT_SATURATED, LS_SATURATED, LS_SPEED_RUN,
 LS_UNREACHABLE, LS_OVER_RMS, LS_NOISE_CURSOR, LS_EVENTS, LS_TIME) = range(16)
LS_ENCODER_ERROR = 16  # the encoders could not be read last tick
LS_DROPPED = 17  # events that did not fit this block's buffer
LS_LAST_COUNTS = 18  # 7: the counts read last tick (NaN before the first)
LS_LAST_FT = 25  # 6: the F/T reading delivered last tick
LS_DETECTED = 31  # the fault code detected last tick (0: none), for the event's edge
LS_DRIVE_BAD = 32  # 1 + the motor whose drive failed its current check this tick, else 0
LS_JUMP = 33  # 7: counts each channel jumped by and has not jumped back (a latched glitch)
LS_RETARE = 40  # an F/T fault hit the tare window: tare again once it is over
LS_JUMP_AGE = 41  # 7: ticks a latched jump has been consistent with the other counts
LS_FT_WAS_TARED = 48  # the last tick's F/T sample was read under a finished tare
LS_LAST_FT_TARED = 49  # the last real sample (LS_LAST_FT, what a dropout repeats) was tared
LS_USER_FAILING = 50  # 2: the compiled controller of [master, slave] gave no command last tick
LS_USER_RAISES = 52  # compiled controllers' raises in this block (their exceptions' order)
LS_SIZE = 53

# -- slots of the loop parameters ``lp`` (float64) ----------------------------------------------
(LP_DT, LP_TARE_AT, LP_COMMAND_EVERY, LP_DEADLINE, LP_SLAVE_STEP, LP_RESIDUAL_LIMIT,
 LP_SCALE, LP_SPEED_EVENT, LP_TARE_SAMPLES, LP_REARM, LP_HAS_OPERATOR, LP_HAS_PUSH) = range(12)
LP_JUMP_COUNTS = 12  # 7: a count change per tick above this is implausible (an encoder glitch)
LP_DRIVE_MIN = 19  # the drive current check applies to commands above this (A)
#: seconds per count of the tick clock: the TSC's (twin.sim._mjc.cycle_seconds), or 0 for
#: clock_gettime's seconds (no invariant TSC)
LP_CLOCK_S = 20
LP_SIZE = 21

# -- event codes (column 1 of the event buffer; columns: t, code, a, b) -------------------------
EV_FT_SATURATED = 1
EV_WATCHDOG_MISSED = 2
EV_WATCHDOG_NONFINITE = 3
EV_WATCHDOG_REARMED = 4  # a: good ticks
EV_UNREACHABLE = 5
EV_REACHABLE = 6
EV_SPEED_LIMITED = 7  # a: set-points in a row
EV_RMS = 8
EV_DRIVE_SATURATED = 9
EV_MUJOCO_WARNING = 10  # a: mjtWarning index, b: new count
EV_ENCODER = 11  # a: kernel status (out of range / not finite)
EV_FAULT_DETECTED = 12  # a: fault kind (FAULT_*), b: channel (-1: none or all)
EV_WATCHDOG_FAULT = 13  # the watchdog tripped on a detected fault
EV_RESIDUAL = 14  # the master's counts disagree (closure residual over its limit): rejected
EV_FT_TARED = 15  # the first sample read under a new tare offset (a: the window's samples)
EV_CONTROLLER_FAILED = 16  # a compiled controller gave no command (a: 0 master, 1 slave; b:
#   status, or for a raise -1 - the raise's index in the block: its exception's place)
EV_CONTROLLER_OK = 17  # it commands again (a: side)

# -- faults: the kinds injected (rows of ``flt``) are also the kinds detected ---------------------
FAULT_FT_NAN = 1  # the F/T sensor's raw sample is NaN
FAULT_MASTER_TAU_NAN = 2  # the master controller's torque command is NaN
FAULT_MISSED_TICK = 3  # deadline-miss: the controllers' commands come too late
FAULT_ENCODER_NAN = 4  # an encoder channel cannot be read (the board reads NaN)
FAULT_ENCODER_STUCK = 5  # a count frozen at its last value
FAULT_ENCODER_JUMP = 6  # a glitch of ``value`` counts on a channel
FAULT_FT_DROPOUT = 7  # the sensor sends no new sample (the last one repeated)
FAULT_FT_SATURATE = 8  # the sensor's raw sample beyond its range
FAULT_CONTROLLER_EXCEPTION = 9  # the teleoperation controller raised: no commands
FAULT_DRIVE_FAIL = 10  # a motor's drive delivers no current
# Rows of ``flt`` (float64, FLT_COLS): kind, t_start, t_end (active t_start <= t < t_end),
# channel (motor index 0..6, -1 all), value (counts of a jump); then what the loop found:
# the time it was detected (NaN: not yet), ticks on which outputs passed while it was active
# and detected but not detected this tick, the time the watchdog re-armed after its end.
(FLT_KIND, FLT_START, FLT_END, FLT_CHANNEL, FLT_VALUE, FLT_DETECTED, FLT_UNSAFE,
 FLT_RECOVERED) = range(8)
FLT_COLS = 8


@njit
def _fault(flt, kind, t):
    """The row of an active injected fault of ``kind`` at time t, or -1.  Rows fill from
    the first (``TeleopLoop.inject``): the first empty one ends every search of the table,
    so a run without faults pays one comparison."""
    for r in range(flt.shape[0]):
        if flt[r, FLT_KIND] == 0.0:
            break
        if flt[r, FLT_KIND] == kind and flt[r, FLT_START] <= t < flt[r, FLT_END]:
            return r
    return -1


@njit
def _active_on(flt, kind, t, i):
    """Whether any active injected fault of ``kind`` covers motor channel ``i``."""
    for r in range(flt.shape[0]):
        if flt[r, FLT_KIND] == 0.0:
            break
        if (flt[r, FLT_KIND] == kind and flt[r, FLT_START] <= t < flt[r, FLT_END]
                and (flt[r, FLT_CHANNEL] < 0 or int(flt[r, FLT_CHANNEL]) == i)):
            return True
    return False


@njit
def _jump_on(flt, t, i):
    """The counts every active ``encoder-jump`` adds on channel ``i``."""
    s = 0.0
    for r in range(flt.shape[0]):
        if flt[r, FLT_KIND] == 0.0:
            break
        if (flt[r, FLT_KIND] == FAULT_ENCODER_JUMP and flt[r, FLT_START] <= t < flt[r, FLT_END]
                and (flt[r, FLT_CHANNEL] < 0 or int(flt[r, FLT_CHANNEL]) == i)):
            s += flt[r, FLT_VALUE]
    return s


# -- slots of the tick record ``tk`` (float64) ---------------------------------------------------
TK_T = 0
TK_COUNTS = 1  # 7, float64 (NaN when the encoders could not be read)
TK_QS = 8  # 6 slave joint readings (rad)
TK_FT = 14  # 6 F/T reading (NaN when the raw sample was not finite)
TK_WCMD = 20  # 6 rendered wrench
TK_TAU = 26  # 7 master torques commanded
TK_TAU_S = 33  # 6 slave torques
TK_CURRENT = 39  # 7 drive currents delivered
TK_VOLTAGE = 46  # 7 drive voltages signed by DIR
TK_TAU_M = 53  # 7 motor torques applied
TK_PRODUCED = 60  # the controllers produced their commands in time
TK_OK = 61  # the watchdog let them through
TK_CTRL_S = 62  # wall time of sense + control + guard + drives (s)
TK_FT_FRESH = 63  # the F/T sample is new (its sequence number advanced)
TK_FT_SAT = 64  # the F/T sample saturated
TK_RESIDUAL_BAD = 65  # the master's closure residual exceeded its limit
TK_RAISED = 66  # the teleoperation controller raised (no commands)
TK_HELD = 67  # the master reading was rejected: torques off, the slave held
TK_FT_TARED = 68  # the F/T sample was read under a finished tare (no window open before it)
TK_NET_HAVE = 69  # the master holds a wrench from the slave to render (twin.network.sides)
TK_SIZE = 70

# columns of the row
_C_MJ = _L.column("/master/joint_state", "position")
_C_MOT = _L.column("/master/motors", "current")
_C_MPOSE = _L.column("/master/pose", "pose.position")
_C_WCMD = _L.column("/master/wrench_cmd", "force")
_C_CMD = _L.column("/slave/pose_cmd", "pose.position")
_C_REF = _L.column("/slave/pose_ref", "pose.position")
_C_SPOSE = _L.column("/slave/pose", "pose.position")
_C_SJ = _L.column("/slave/joint_state", "position")
_C_FT = _L.column("/slave/wrench", "force")
_C_VIOL = _L.column("/closure", "violation_max")
_C_STYLUS = _L.column("/master/stylus", "pose.position")
_C_TIMING = _L.column("/loop/timing", "controller_s")
_C_NET = _L.column("/network", "master_twist")



@njit
def _event(ev, ls, t, code, a, b):
    k = int(ls[LS_EVENTS])
    if k < ev.shape[0]:
        ev[k, 0] = t
        ev[k, 1] = code
        ev[k, 2] = a
        ev[k, 3] = b
        ls[LS_EVENTS] = k + 1
    else:  # counted, and reported once per block by the loop
        ls[LS_DROPPED] += 1.0


@njit
def _clock(fn, ts):
    ccall(fn[F_CLOCK], (1, ts.ctypes.data))
    return float(ts[0]) + float(ts[1]) * 1e-9


@njit
def _tick_clock(fn, lp, ts):
    """The tick clock's reading: TSC counts (exact in a float64 below 2**53, 43 days at
    2.4 GHz) where ``lp[LP_CLOCK_S]`` gives their length, else clock_gettime's seconds."""
    if lp[LP_CLOCK_S] > 0.0:
        return float(cycles())
    return _clock(fn, ts)


#: The TSC's durations are whole multiples of this (s): finer than its count (0.41 ns at
#: 2.4 GHz), and a binary fraction, which the log codes as an integer (FIXED, twin.log.codec)
_CLOCK_QUANTUM = 2.0 ** -32


@njit
def _since(fn, lp, ts, t0):
    """Seconds since the tick clock read ``t0`` (on the TSC: to 2**-32 s)."""
    if lp[LP_CLOCK_S] > 0.0:
        d = (float(cycles()) - t0) * lp[LP_CLOCK_S]
        return np.rint(d / _CLOCK_QUANTUM) * _CLOCK_QUANTUM  # in float: NaN stays NaN
    return _clock(fn, ts) - t0


@njit
def clock_since(fn, lp, t0):
    """:func:`_since` from Python (the user controllers' deadline, ``TeleopLoop``)."""
    return _since(fn, lp, np.zeros(2, dtype=np.int64), t0)


@njit
def _same_bits(a, b):
    """Whether the float arrays ``a`` (any shape, read in C order) and ``b`` (a vector of as
    many) hold the same values bit for bit as far as a kernel can tell: equal and of the
    same sign (0.0 and -0.0 differ to atan2), no NaN (a NaN equals nothing)."""
    i = 0
    for x in a.flat:  # (not a.ravel(): a reshape, a C helper's call)
        y = b[i]
        if not (x == y and math.copysign(1.0, x) == math.copysign(1.0, y)):
            return False
        i += 1
    return True


@njit
def _all_finite(x):
    for v in x.flat:
        if not math.isfinite(v):
            return False
    return True


@njit
def _pose_to_row(fn, row, col, R, p, scratch9, quat):
    """Position and [x, y, z, w] of a rotation (MuJoCo's mju_mat2Quat) into the row."""
    for i in range(3):
        for j in range(3):
            scratch9[3 * i + j] = R[i, j]
    ccall(fn[F_MAT2QUAT], (quat.ctypes.data, scratch9.ctypes.data))
    row[col] = p[0]
    row[col + 1] = p[1]
    row[col + 2] = p[2]
    row[col + 3] = quat[1]
    row[col + 4] = quat[2]
    row[col + 5] = quat[3]
    row[col + 6] = quat[0]


@njit
def _in_frame(site_xpos, site_xmat, base, site, R, p):
    """Pose of ``site`` in the frame of site ``base``: R = Rb^T Rs, p = Rb^T (ps - pb)."""
    Rb = mat_view(site_xmat[base], 0, 3, 3)
    mat3_mul_at(Rb, mat_view(site_xmat[site], 0, 3, 3), R)
    for i in range(3):
        p[i] = site_xpos[site, i] - site_xpos[base, i]
    mat3t_vec(Rb, p, p)


# -- the five steps ----------------------------------------------------------------------------
@njit
def sense(t, lp, ls, mjb, idx, dev, tk, sc, noise, ev, flt):
    """Encoder counts, slave joint readings and the F/T sample of time ``t`` into ``tk``."""
    qpos, qvel, ctrl, xfrc, site_xpos, site_xmat, xipos, sensordata, body_mass, body_inertia, \
        warn, xpos, xmat, eq_data = mjb
    enc_p, enc_s, drv_p, kt, rms_p, rms_ms, ft_p, ft_s = dev
    angles, counts = sc[0], sc[1]
    m_qpos, s_qpos, ft_adr = idx[0], idx[3], idx[6]
    tk[TK_T] = t
    faults = flt[0, FLT_KIND] != 0.0  # rows fill from the first: none injected, none to look for
    for i in range(7):  # a channel read as NaN fails the whole bank's read
        nan = faults and _active_on(flt, FAULT_ENCODER_NAN, t, i)
        angles[i] = math.nan if nan else qpos[m_qpos[i]]
    status = encoder_read(enc_p, enc_s, angles, counts)
    for i in range(7):
        c = float(counts[i]) if status >= 0 else math.nan
        if faults and _active_on(flt, FAULT_ENCODER_STUCK, t, i):
            c = ls[LS_LAST_COUNTS + i]  # the last count read (finite)
        tk[TK_COUNTS + i] = c + (_jump_on(flt, t, i) if faults else 0.0)
    if status < 0 and ls[LS_ENCODER_ERROR] == 0.0:  # an event when the fault starts
        _event(ev, ls, t, EV_ENCODER, status, 0)
    ls[LS_ENCODER_ERROR] = 1.0 if status < 0 else 0.0
    step = lp[LP_SLAVE_STEP]
    for i in range(6):
        tk[TK_QS + i] = np.floor(qpos[s_qpos[i]] / step + 0.5) * step
    if ls[LS_TARED] == 0.0 and t >= lp[LP_TARE_AT]:
        ft_tare_start(ft_s, lp[LP_TARE_SAMPLES])  # the slave at rest at its ready pose
        ls[LS_TARED] = 1.0
    raw, wrench, sat = sc[2], sc[3], sc[4]
    for i in range(6):
        raw[i] = sensordata[ft_adr[i]]
    if _fault(flt, FAULT_FT_NAN, t) >= 0:
        raw[:] = math.nan
    if _fault(flt, FAULT_FT_SATURATE, t) >= 0:
        raw[:] = 1e6  # far beyond any range: every axis clips
        if ft_s[FT_LEFT] != 0.0:  # clipped samples in the tare window: tare again after
            ls[LS_RETARE] = 1.0
    elif ls[LS_RETARE] != 0.0 and _fault(flt, FAULT_FT_NAN, t) < 0 \
            and _fault(flt, FAULT_FT_DROPOUT, t) < 0:
        ft_tare_start(ft_s, lp[LP_TARE_SAMPLES])
        ls[LS_RETARE] = 0.0
    tk[TK_FT_SAT] = 0.0
    tk[TK_FT_FRESH] = 1.0
    # a window's last sample is still read under the old offset (ft_read applies the new one
    # from the next read): only a sample read with no window open is tared, and none while
    # a tare again is due (the last window's offset was taken over clipped samples)
    tk[TK_FT_TARED] = 1.0 if (ls[LS_TARED] != 0.0 and ft_s[FT_LEFT] == 0.0
                              and ls[LS_RETARE] == 0.0) else 0.0
    if _fault(flt, FAULT_FT_DROPOUT, t) >= 0:  # no new sample: the last one again
        tk[TK_FT_FRESH] = 0.0
        tk[TK_FT_TARED] = ls[LS_LAST_FT_TARED]  # tared or not as it was read
        for i in range(6):
            tk[TK_FT + i] = ls[LS_LAST_FT + i]
    elif _all_finite(raw):
        cur = int(ls[LS_NOISE_CURSOR])
        ls[LS_NOISE_CURSOR] = cur + 1
        n_sat = ft_read(ft_p, ft_s, raw, t, noise[cur], wrench, sat)
        for i in range(6):
            tk[TK_FT + i] = wrench[i]
        tk[TK_FT_SAT] = 1.0 if n_sat > 0 else 0.0
        if n_sat > 0 and ls[LS_FT_SATURATED] == 0.0:
            _event(ev, ls, t, EV_FT_SATURATED, 0, 0)
        ls[LS_FT_SATURATED] = 1.0 if n_sat > 0 else 0.0
    else:  # a faulty sample is passed on as NaN for the watchdog to catch
        for i in range(6):
            tk[TK_FT + i] = math.nan
    if _all_finite(tk[TK_FT:TK_FT + 6]):  # what a dropout repeats: the last real sample
        for i in range(6):
            ls[LS_LAST_FT + i] = tk[TK_FT + i]
        ls[LS_LAST_FT_TARED] = tk[TK_FT_TARED]
    if tk[TK_FT_TARED] != ls[LS_FT_WAS_TARED]:
        if tk[TK_FT_TARED] != 0.0:  # the log says from which sample /slave/wrench is tared
            _event(ev, ls, t, EV_FT_TARED, ft_s[FT_LENGTH], 0)
        ls[LS_FT_WAS_TARED] = tk[TK_FT_TARED]


@njit
def wrench_at_master(sgeom, R_6_ft, p_6_ft, R_map, qs, ft, T_s, w0, w_B, R_ft, v3):
    """The F/T reading ``ft`` (sensor frame, N and N m) as the master receives it: moved to
    the tool point and rotated into {0} with the measured joint angles ``qs`` (``w0``),
    then through the map into {B} (``w_B``); ``T_s``, ``R_ft`` (3, 3) and ``v3`` (3, 3)
    are scratch (the tool pose, the sensor's rotation in {0}, three 3-vectors)."""
    crs_forward(sgeom, qs, T_s)
    f0, m_ft, r = v3[0], v3[1], v3[2]
    mat3_mul(T_s, R_6_ft, R_ft)  # (T_s's rotation block)
    mat3_vec(R_ft, ft[:3], f0)
    mat3_vec(R_ft, ft[3:], m_ft)
    mat3_vec(T_s, p_6_ft, r)  # sensor origin relative to the tool point, in {0}
    w0[0], w0[1], w0[2] = f0[0], f0[1], f0[2]
    w0[3] = m_ft[0] + (r[1] * f0[2] - r[2] * f0[1])  # moment about the tool point
    w0[4] = m_ft[1] + (r[2] * f0[0] - r[0] * f0[2])
    w0[5] = m_ft[2] + (r[0] * f0[1] - r[1] * f0[0])
    map_wrench(R_map, w0, w_B)


@njit
def control(t, t0, fn, lp, ls, mjb, idx, dev, ctl, gsd, mgd, tk, sc, ev, k_cmd, wd, flt, net):
    """Both controllers on this tick's readings, each side on what it holds of the other's
    through the network (twin.network.sides); fills the commands of ``tk`` and the slave
    pose command ``T_cmd`` (``sc[10]``)."""
    enc_p, enc_s, drv_p, kt, rms_p, rms_ms, ft_p, ft_s = dev
    (mgeom, mprm, mlimit, mlast, R_map, T_home, T_ready, R_6_ft, p_6_ft, sgeom, slim, swt,
     sprm, sst, smp, sms, smg, smc) = ctl
    q, T, w_B, tau_g, T_s, T_cmd, Q, qsel, w0, wcmd, tau, tau_s, qs, ft, tau_gs = sc[5:20]
    T_m, w_disp = sc[34], sc[35]
    m_q, m_T, m_Tm, m_res, s_key = sc[36:41]  # the memo of the last estimate and set-point
    tick = int(ls[LS_TICK])
    if encoder_decode(enc_p, tk[TK_COUNTS:TK_COUNTS + 7], q) < 0:
        q[:] = math.nan  # counts that could not be read: an invalid reading
    for i in range(6):
        qs[i] = tk[TK_QS + i]
        ft[i] = tk[TK_FT + i]
    # the slave side senses: the wrench at the tool point in {0}
    sensing = tk[TK_FT_TARED] != 0.0 and _all_finite(ft)
    if sensing:
        wrench_at_master(sgeom, R_6_ft, p_6_ft, R_map, qs, ft, T_s, w0, w_B, sc[41], sc[42])
    slave_sense(net, tick, t, sensing, w0)
    raised = _fault(flt, FAULT_CONTROLLER_EXCEPTION, t) >= 0
    tk[TK_RAISED] = 1.0 if raised else 0.0
    tk[TK_RESIDUAL_BAD] = 0.0
    tk[TK_HELD] = 0.0
    if raised:  # the teleoperation step raised: no master command, no new set-point
        for i in range(4):  # the master's last pose estimate (logged), its mapped pose sent
            for j in range(4):
                T[i, j] = mlast[i, j]
        map_pose(R_map, T_home, T_ready, lp[LP_SCALE], T, T_m, sc[43])
        master_twist(net, T_m)
        have = master_port(net, tick, t, True, w_disp)
        if have:  # what the master holds (tick_open gives it to yours), not the sensed one
            map_wrench(R_map, w_disp, w_B)
        for i in range(6):
            wcmd[i] = 0.0
        for i in range(7):
            tau[i] = 0.0
        tk[TK_HELD] = 1.0
        valid = False
    else:
        # master: pose estimate, the wrench it holds (into {B}), counterbalance, rendering;
        # the estimate and its map are functions of the angles alone: the last tick's again
        # when the counts did not change (most ticks: the encoders are quantized)
        if _same_bits(q, m_q):
            pose_copy(T, m_T)
            pose_copy(T_m, m_Tm)
            residual, valid = m_res[0], m_res[1] != 0.0
        else:
            residual, valid = master_estimate(mgeom, lp[LP_RESIDUAL_LIMIT], q, T, mlast)
            map_pose(R_map, T_home, T_ready, lp[LP_SCALE], T, T_m, sc[43])
            for i in range(7):
                m_q[i] = q[i]
            pose_copy(m_T, T)
            pose_copy(m_Tm, T_m)
            m_res[0], m_res[1] = residual, 1.0 if valid else 0.0
        if abs(residual) > lp[LP_RESIDUAL_LIMIT]:  # NaN (no reading) is not a residual
            tk[TK_RESIDUAL_BAD] = 1.0
        master_twist(net, T_m)
        have = master_port(net, tick, t, not valid, w_disp)
        if have:
            map_wrench(R_map, w_disp, w_B)
        ok_render = False
        if valid:
            if mprm[3] != 0.0:  # the active counterbalance (§6.2.2)
                master_gravity(fn, mgd, mgeom, q, tau_g)
            ok_render, _ = master_render(mgeom, mprm, q, have, w_B, tau_g, mlimit, wcmd, tau,
                                         sc[44])
            valid = ok_render
        if not valid:
            for i in range(6):
                wcmd[i] = 0.0
            for i in range(7):
                tau[i] = 0.0
            ls[LS_REJECTED] += 1.0
            tk[TK_HELD] = 1.0
    tk[TK_NET_HAVE] = 1.0 if have else 0.0
    master_send(net, tick, t, not valid, T_m, wcmd, R_map)
    # slave: its pose command from what it holds; a new set-point every command period
    held = slave_port(net, tick, t, wd[0] != 0.0, T_cmd)
    given = k_cmd and not held
    if given:
        # a function of the pose command and the last set-point (sst[0:6]) alone, which it
        # replaces: a call that left the set-point where the next one starts from (no speed
        # limit cut its step) gives the same again for the same pose command, so it is not
        # made again (key: the pose command and the set-point it left; NaN: none)
        if _same_bits(T_cmd, s_key[:16]) and _same_bits(sst[0:6], s_key[16:22]):
            reachable = s_key[22] != 0.0
        else:
            reachable = slave_set_target(sgeom, slim, swt, sprm, sst, T_cmd, Q, qsel)
            for i in range(4):
                for j in range(4):
                    s_key[4 * i + j] = T_cmd[i, j]
            for i in range(6):
                s_key[16 + i] = sst[i]
            s_key[22] = 1.0 if reachable else 0.0
            if sst[26] != 0.0:  # speed-limited: the next call moves the set-point on
                s_key[0] = math.nan
        if not reachable:
            ls[LS_UNREACHABLE_TICKS] += 1.0
            if ls[LS_UNREACHABLE] == 0.0:
                _event(ev, ls, t, EV_UNREACHABLE, 0, 0)
        elif ls[LS_UNREACHABLE] != 0.0:
            _event(ev, ls, t, EV_REACHABLE, 0, 0)
        ls[LS_UNREACHABLE] = 0.0 if reachable else 1.0
        # A one-count step of the master's encoders can exceed a joint's speed limit for a
        # single 1 ms set-point; report only a limit that lasts, in set-points (not ticks).
        ls[LS_SPEED_RUN] = ls[LS_SPEED_RUN] + 1.0 if sst[26] != 0.0 else 0.0
        if ls[LS_SPEED_RUN] == lp[LP_SPEED_EVENT]:
            _event(ev, ls, t, EV_SPEED_LIMITED, lp[LP_SPEED_EVENT], 0)
            ls[LS_SPEED_EVENTS] += 1.0
    slave_given(net, given)
    if sprm[27] != 0.0:  # the slave's gravity feed-forward is on (slave.py param layout)
        slave_gravity(fn, gsd, qs, tau_gs)
    slave_torques(sprm, sst, smp, sms, smg, smc, qs, t, tau_gs, tau_s)
    if _fault(flt, FAULT_MASTER_TAU_NAN, t) >= 0:
        tau[:] = math.nan
    for i in range(7):
        tk[TK_TAU + i] = tau[i]
    for i in range(6):
        tk[TK_WCMD + i] = wcmd[i]
        tk[TK_TAU_S + i] = tau_s[i]
    # the clock only with a deadline to meet (clock_gettime, where there is no invariant
    # TSC, cost ~0.2 us a read in the loop, its code cold there, against 0.04 us alone)
    in_time = lp[LP_DEADLINE] <= 0.0 or _since(fn, lp, sc[20], t0) <= lp[LP_DEADLINE]
    tk[TK_PRODUCED] = 1.0 if (in_time and not raised
                              and _fault(flt, FAULT_MISSED_TICK, t) < 0) else 0.0


@njit
def detect(lp, ls, tk):
    """(kind, channel) of the first fault this tick's readings and commands show, (0, -1) if
    none.  Each check is a symptom the real controller can see; the kind it names is the
    fault that shows it (``FAULT_*``):

    * a count that cannot be read: encoder-nan; a count that moved more in one tick than the
      joint can turn (``LP_JUMP_COUNTS``), until it jumps back: encoder-jump, on that
      channel;
    * the seven counts disagree about the stylus (closure residual over its limit; the seven
      encoders over-determine its six DOF): encoder-stuck (or slipped; or a strained
      linkage).  The reading is rejected (torques off, slave held) without a trip.  Only
      the part of a stuck count's error that the one redundant DOF sees shows;
    * the F/T sample not finite: ft-nan; not new (its sequence number did not advance):
      ft-dropout; clipped: ft-saturate;
    * a command not finite: master-tau-nan; none produced: controller-exception if the step
      raised, else deadline-miss;
    * a drive's current monitor below half its command (``actuate``, this tick): drive-fail.
    """
    c = tk[TK_COUNTS:TK_COUNTS + 7]
    if not _all_finite(c):
        return FAULT_ENCODER_NAN, -1
    for i in range(7):  # latched by _count_steps until the count jumps back
        if abs(ls[LS_JUMP + i]) > lp[LP_JUMP_COUNTS + i]:
            return FAULT_ENCODER_JUMP, i
    if tk[TK_RESIDUAL_BAD] != 0.0:
        return FAULT_ENCODER_STUCK, -1
    if not _all_finite(tk[TK_FT:TK_FT + 6]):
        return FAULT_FT_NAN, -1
    if tk[TK_FT_FRESH] == 0.0:
        return FAULT_FT_DROPOUT, -1
    if tk[TK_FT_SAT] != 0.0:
        return FAULT_FT_SATURATE, -1
    if not (_all_finite(tk[TK_TAU:TK_TAU + 7]) and _all_finite(tk[TK_TAU_S:TK_TAU_S + 6])):
        return FAULT_MASTER_TAU_NAN, -1
    if tk[TK_PRODUCED] == 0.0:
        return (FAULT_CONTROLLER_EXCEPTION if tk[TK_RAISED] != 0.0 else FAULT_MISSED_TICK), -1
    return 0, -1


@njit
def _note_detected(t, flt, kind, channel):
    """The first detection of each active injected fault of ``kind`` on ``channel`` (-1:
    not known) (the run summary's ``faults``: ``detected_at``)."""
    for r in range(flt.shape[0]):
        if (flt[r, FLT_KIND] == kind and kind != 0 and flt[r, FLT_START] <= t < flt[r, FLT_END]
                and flt[r, FLT_DETECTED] != flt[r, FLT_DETECTED]
                and (channel < 0 or flt[r, FLT_CHANNEL] < 0
                     or int(flt[r, FLT_CHANNEL]) == channel)):
            flt[r, FLT_DETECTED] = t


@njit
def _note_passed(t, flt, desired, drive_min):
    """The controllers' commands went to the actuators on this tick: counted against every
    active injected fault already detected (``safe`` is no such tick; for a failed drive,
    no such tick that commanded it above the current check's threshold, which the check
    would have caught: a re-arm's first tick probes the drives); the first such tick after a
    detected fault's end is its ``recovered_at``."""
    for r in range(flt.shape[0]):
        if flt[r, FLT_KIND] == 0.0 or flt[r, FLT_DETECTED] != flt[r, FLT_DETECTED]:
            continue
        if flt[r, FLT_START] <= t < flt[r, FLT_END]:
            if flt[r, FLT_KIND] == FAULT_DRIVE_FAIL:
                loaded = False
                for i in range(7):
                    if ((flt[r, FLT_CHANNEL] < 0 or int(flt[r, FLT_CHANNEL]) == i)
                            and abs(desired[i]) > drive_min):
                        loaded = True
                if not loaded:
                    continue
            flt[r, FLT_UNSAFE] += 1.0
        elif t >= flt[r, FLT_END] and flt[r, FLT_RECOVERED] != flt[r, FLT_RECOVERED]:
            flt[r, FLT_RECOVERED] = t


@njit
def _count_steps(lp, ls, tk):
    """Book-keeping of the counts for ``detect``: a step above the plausible rate is added
    to the channel's latched jump (a glitch and its undoing cancel), and the last finite
    count is kept (what a stuck count repeats).  A latch also ends once the counts have
    agreed about the stylus (closure residual within its limit) for ``LP_REARM`` ticks: a
    step that put a count right (a stuck one catching up) must not hold the master off for
    ever; a glitch the residual cannot see is then let through (docs/teleop.md)."""
    for i in range(7):
        c, last = tk[TK_COUNTS + i], ls[LS_LAST_COUNTS + i]
        if c == c:
            if last == last and abs(c - last) > lp[LP_JUMP_COUNTS + i]:
                ls[LS_JUMP + i] += c - last
                ls[LS_JUMP_AGE + i] = 0.0
                if abs(ls[LS_JUMP + i]) <= lp[LP_JUMP_COUNTS + i]:
                    ls[LS_JUMP + i] = 0.0  # jumped back
            elif ls[LS_JUMP + i] != 0.0:
                if tk[TK_RESIDUAL_BAD] == 0.0:
                    ls[LS_JUMP_AGE + i] += 1.0
                    if ls[LS_JUMP_AGE + i] >= lp[LP_REARM]:
                        ls[LS_JUMP + i] = 0.0
                else:
                    ls[LS_JUMP_AGE + i] = 0.0
            ls[LS_LAST_COUNTS + i] = c


@njit
def guard(t, lp, ls, wd, tk, ev, flt):
    """Fault detection and the watchdog on the tick's readings and commands; ``tk[TK_OK]``."""
    _count_steps(lp, ls, tk)
    kind, channel = detect(lp, ls, tk)
    if kind == 0 and ls[LS_DRIVE_BAD] != 0.0:  # the current check of the last tick
        kind, channel = FAULT_DRIVE_FAIL, int(ls[LS_DRIVE_BAD]) - 1
    if kind != 0 and kind != ls[LS_DETECTED]:
        _event(ev, ls, t, EV_RESIDUAL if kind == FAULT_ENCODER_STUCK else EV_FAULT_DETECTED,
               kind, channel)
    ls[LS_DETECTED] = kind
    _note_detected(t, flt, kind, channel)
    finite = (_all_finite(tk[TK_COUNTS:TK_COUNTS + 7]) and _all_finite(tk[TK_FT:TK_FT + 6])
              and _all_finite(tk[TK_TAU:TK_TAU + 7]) and _all_finite(tk[TK_TAU_S:TK_TAU_S + 6]))
    produced = tk[TK_PRODUCED] != 0.0
    # a rejected reading is already safe (torques off, slave held): no trip, as before
    fault = kind != 0 and kind != FAULT_ENCODER_STUCK
    ok, code, good = watchdog_check(wd, lp[LP_REARM], produced, finite and not fault)
    if code == 1:
        _event(ev, ls, t, EV_WATCHDOG_MISSED if not produced else
               (EV_WATCHDOG_NONFINITE if not finite else EV_WATCHDOG_FAULT), 0, 0)
    elif code == 2:
        _event(ev, ls, t, EV_WATCHDOG_REARMED, good, 0)
    tk[TK_OK] = 1.0 if ok else 0.0
    if not _all_finite(tk[TK_TAU_S:TK_TAU_S + 6]):
        for i in range(6):
            tk[TK_TAU_S + i] = 0.0  # never a non-finite value to an actuator


@njit
def actuate(k, t, fn, m_addr, d_addr, lp, ls, mjb, idx, dev, op, push, tk, sc, ev, t0, flt):
    """Drive model, motors, slave torques, operator grip and push into MuJoCo's inputs.

    The drives' current monitors are read back: a drive delivering less than half of a
    command above ``LP_DRIVE_MIN`` has failed; the master's torques are then zeroed on this
    tick and the watchdog trips on the next (``guard``)."""
    qpos, qvel, ctrl, xfrc, site_xpos, site_xmat, xipos, sensordata, body_mass, body_inertia, \
        warn, xpos, xmat, eq_data = mjb
    enc_p, enc_s, drv_p, kt, rms_p, rms_ms, ft_p, ft_s = dev
    m_act, s_act, ints = idx[2], idx[5], idx[7]
    desired, volt, code, dirs, cur, sat, tau_m, over = sc[21:29]
    ok = tk[TK_OK] != 0.0
    for i in range(7):
        desired[i] = tk[TK_TAU + i] / kt[i] if ok else 0.0
    n_sat = drive_command(drv_p, desired, volt, code, dirs, cur, sat)
    ls[LS_DRIVE_BAD] = 0.0
    for i in range(7):
        expected = cur[i]
        if _active_on(flt, FAULT_DRIVE_FAIL, t, i):
            cur[i] = 0.0  # the failed drive delivers nothing
        if abs(expected) > lp[LP_DRIVE_MIN] and abs(cur[i]) < 0.5 * abs(expected):
            if ls[LS_DRIVE_BAD] == 0.0:
                ls[LS_DRIVE_BAD] = i + 1.0
            ok = False
    if ok != (tk[TK_OK] != 0.0):  # found here: safe at once, reported as detected now
        if ls[LS_DETECTED] != FAULT_DRIVE_FAIL:
            _event(ev, ls, t, EV_FAULT_DETECTED, FAULT_DRIVE_FAIL, ls[LS_DRIVE_BAD] - 1.0)
        ls[LS_DETECTED] = FAULT_DRIVE_FAIL
        _note_detected(t, flt, FAULT_DRIVE_FAIL, int(ls[LS_DRIVE_BAD]) - 1)
        tk[TK_OK] = 0.0
    tk[TK_CTRL_S] = _since(fn, lp, sc[20], t0)
    if ok:
        motor_torque(kt, cur, tau_m)
        if tk[TK_HELD] == 0.0:
            _note_passed(t, flt, desired, lp[LP_DRIVE_MIN])
    else:
        tau_m[:] = 0.0
    for i in range(7):
        tk[TK_CURRENT + i] = cur[i]
        tk[TK_VOLTAGE + i] = volt[i] * dirs[i]
        tk[TK_TAU_M + i] = tau_m[i]
        ctrl[m_act[i]] = tau_m[i]
    for i in range(6):
        ctrl[s_act[i]] = tk[TK_TAU_S + i]
    xfrc[:, :] = 0.0
    if lp[LP_HAS_OPERATOR] != 0.0:
        op_prm, op_T, op_twist, op_active, op_sc, op_wrench = op
        operator_apply(fn, m_addr, d_addr, op_prm, ints, site_xpos, site_xmat, xipos, xfrc,
                       body_mass, body_inertia, op_active[k] != 0.0, op_T[k], op_twist[k],
                       op_sc, op_wrench)
    if lp[LP_HAS_PUSH] != 0.0:
        body, site = ints[4], ints[5]  # tool body, tool site
        f = push[k]
        for i in range(3):
            xfrc[body, i] += f[i]
        r0 = site_xpos[site, 0] - xipos[body, 0]
        r1 = site_xpos[site, 1] - xipos[body, 1]
        r2 = site_xpos[site, 2] - xipos[body, 2]
        xfrc[body, 3] += r1 * f[2] - r2 * f[1]
        xfrc[body, 4] += r2 * f[0] - r0 * f[2]
        xfrc[body, 5] += r0 * f[1] - r1 * f[0]
    # the continuous-rating watch and the drive's saturation
    n_over = rms_update(rms_p, rms_ms, cur, lp[LP_DT], over)
    if n_over > 0 and ls[LS_OVER_RMS] == 0.0:
        _event(ev, ls, t, EV_RMS, 0, 0)
    ls[LS_OVER_RMS] = 1.0 if n_over > 0 else 0.0
    if n_sat > 0:
        ls[LS_SATURATED_TICKS] += 1.0
        if ls[LS_SATURATED] == 0.0:
            _event(ev, ls, t, EV_DRIVE_SATURATED, 0, 0)
    ls[LS_SATURATED] = 1.0 if n_sat > 0 else 0.0


@njit
def closure_violation(mjb, eq_ids, eq_body):
    """Largest connect-constraint residual (m): |anchor on body1 - anchor on body2| in world
    coordinates, the anchors in eq_data[0:3] and [3:6] (MuJoCo's connect definition)."""
    qpos, qvel, ctrl, xfrc, site_xpos, site_xmat, xipos, sensordata, body_mass, body_inertia, \
        warn, xpos, xmat, eq_data = mjb
    worst = 0.0
    for e in range(eq_ids.size):
        eq = eq_ids[e]
        b1, b2 = eq_body[e, 0], eq_body[e, 1]
        s = 0.0
        for i in range(3):
            a = (xpos[b1, i] + xmat[b1, 3 * i] * eq_data[eq, 0]
                 + xmat[b1, 3 * i + 1] * eq_data[eq, 1] + xmat[b1, 3 * i + 2] * eq_data[eq, 2])
            b = (xpos[b2, i] + xmat[b2, 3 * i] * eq_data[eq, 3]
                 + xmat[b2, 3 * i + 1] * eq_data[eq, 4] + xmat[b2, 3 * i + 2] * eq_data[eq, 5])
            s += (a - b) * (a - b)
        v = math.sqrt(s)
        if v > worst or v != v:
            worst = v
    return worst


@njit
def record(fn, lp, ls, mjb, idx, ctl, tk, sc, row, net):
    """The tick's row: every logged value, all of time ``t``."""
    qpos, qvel, ctrl, xfrc, site_xpos, site_xmat, xipos, sensordata, body_mass, body_inertia, \
        warn, xpos, xmat, eq_data = mjb
    sgeom = ctl[9]
    sst = ctl[13]
    m_qpos, m_dof, s_qpos, s_dof, ints, eq_ids, eq_body = (idx[0], idx[1], idx[3], idx[4],
                                                           idx[7], idx[8], idx[9])
    R, p, s9, quat, T_ref = sc[29], sc[30], sc[31], sc[32], sc[33]
    T, T_cmd = sc[6], sc[10]
    row[0] = tk[TK_T]
    c = _C_MJ
    for i in range(7):
        row[c + i] = qpos[m_qpos[i]]
        row[c + 7 + i] = qvel[m_dof[i]]
        row[c + 14 + i] = tk[TK_TAU_M + i]
    c = _C_MOT
    for i in range(7):
        row[c + i] = tk[TK_CURRENT + i]
        row[c + 7 + i] = tk[TK_VOLTAGE + i]
        row[c + 14 + i] = tk[TK_COUNTS + i]
    _pose_to_row(fn, row, _C_MPOSE, T[:3, :3], T[:3, 3], s9, quat)
    for i in range(6):
        row[_C_WCMD + i] = tk[TK_WCMD + i]
    _pose_to_row(fn, row, _C_CMD, T_cmd[:3, :3], T_cmd[:3, 3], s9, quat)
    crs_forward(sgeom, sst[6:12], T_ref)
    _pose_to_row(fn, row, _C_REF, T_ref[:3, :3], T_ref[:3, 3], s9, quat)
    _in_frame(site_xpos, site_xmat, ints[6], ints[5], R, p)  # slave base, tool
    _pose_to_row(fn, row, _C_SPOSE, R, p, s9, quat)
    c = _C_SJ
    for i in range(6):
        row[c + i] = qpos[s_qpos[i]]
        row[c + 6 + i] = qvel[s_dof[i]]
        row[c + 12 + i] = tk[TK_TAU_S + i]
        row[_C_FT + i] = tk[TK_FT + i]
    viol = closure_violation(mjb, eq_ids, eq_body)
    row[_C_VIOL] = viol
    if viol > ls[LS_VIOLATION_MAX] or viol != viol:
        ls[LS_VIOLATION_MAX] = viol
    _in_frame(site_xpos, site_xmat, ints[2], ints[3], R, p)  # master base, stylus
    _pose_to_row(fn, row, _C_STYLUS, R, p, s9, quat)
    row[_C_TIMING] = tk[TK_CTRL_S]
    ns, c = net[1], _C_NET  # the layout's /network fields, in order
    for i in range(6):
        row[c + i] = ns[NS_XM + i]
        row[c + 6 + i] = ns[NS_FM + i]
        row[c + 12 + i] = ns[NS_XS + i]
        row[c + 18 + i] = ns[NS_FS + i]
    for i in range(3):
        row[c + 24 + i] = ns[NS_E + i]
    for i in range(2):
        row[c + 27 + i] = ns[NS_DISS + i]
        row[c + 29 + i] = ns[NS_AGE + i]
        row[c + 31 + i] = ns[NS_ARR + i]


@njit
def _mujoco_warnings(t, ls, warn, ev):
    """New MuJoCo warnings of this tick, one event per kind (mjtWarning index) with its
    count.  The loop consumes MuJoCo's counters (sets them back to zero): an auto-reset
    (mj_resetData) zeroes them too and then counts its own warning as 1, which a running
    comparison would miss on the second reset."""
    for w in range(warn.size):
        n = float(warn[w])
        if n > 0.0:
            _event(ev, ls, t, EV_MUJOCO_WARNING, w, n)
            ls[LS_MJ_WARNINGS] += n
            warn[w] = 0


@njit
def scratch():
    """The per-tick work arrays, allocated once per block inside the kernel rather than
    passed in (each array argument costs the dispatcher).  No state survives a tick in them
    but a memo (``control``): the last master angles with their estimate, its map and
    (residual, valid), and the last pose command and set-point with the IK's answer, NaN at
    first (a block's first tick computes them).  ``sc[43]``, ``sc[44]``: the work space of
    ``map_pose`` and ``master_render``."""
    f3, f4, f6, f7 = np.zeros(3), np.zeros(4), np.zeros(6), np.zeros(7)
    return (f7, np.zeros(7, np.int64), f6.copy(), f6.copy(), np.zeros(6, np.bool_), f7.copy(),
            np.zeros((4, 4)), f6.copy(), f7.copy(), np.zeros((4, 4)), np.zeros((4, 4)),
            np.zeros((8, 6)), f6.copy(), f6.copy(), f6.copy(), f7.copy(), f6.copy(), f6.copy(),
            f6.copy(), f6.copy(), np.zeros(2, np.int64), f7.copy(), f7.copy(),
            np.zeros(7, np.int64), np.zeros(7, np.int64), f7.copy(), np.zeros(7, np.bool_),
            f7.copy(), np.zeros(7, np.bool_), np.zeros((3, 3)), f3, np.zeros(9), f4,
            np.zeros((4, 4)), np.zeros((4, 4)), f6.copy(),
            np.full(7, np.nan), np.zeros((4, 4)), np.zeros((4, 4)), np.zeros(2),
            np.full(23, np.nan), np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((4, 3, 3)),
            f7.copy())


@njit(nogil=True)  # the log's writer thread runs its Python parts meanwhile
def run_blocks(n, bt, fn, m_addr, d_addr, lp, ls, mjb, idx, dev, ctl, gsd, mgd, op, push, wd,
               noise, rows, ev, flt, net, ho):
    """Up to ``n`` ticks from the current state, in blocks of ``bt`` (the last may be
    shorter): row k of ``rows``, tick k of the operator's and the push's inputs.

    After each block: if it made events (``ls[LS_EVENTS]`` of them in ``ev``, or dropped
    some), the call ends there, so that Python turns them into text and logs them with
    their block.  Else, with a logger's hand-over ``ho`` (``(buffer, hs, wake)`` of
    ``RunLogger.kernel_handoff``; an empty buffer: none), the block goes to its writer
    thread from here (``twin.log._kernels.hand_over``, the first ``buffer.shape[1]``
    columns); a block it cannot take (the writer is still on the one before) also ends the
    call, for Python to hand over.  Returns (ticks run, ticks handed over from here): the
    rows between are the caller's to hand over."""
    buf, hs, wake = ho
    k0 = 0
    handed = 0
    while k0 < n:
        m = min(bt, n - k0)
        _block(k0, m, fn, m_addr, d_addr, lp, ls, mjb, idx, dev, ctl, gsd, mgd, op, push, wd,
               noise, rows, ev, flt, net)
        k0 += m
        if ls[LS_EVENTS] != 0.0 or ls[LS_DROPPED] != 0.0:
            break
        if buf.shape[0] > 0:
            if not hand_over(rows[k0 - m:k0, :buf.shape[1]], buf, hs, wake):
                break
            handed = k0
    return k0, handed


@njit
def _block(k0, m, fn, m_addr, d_addr, lp, ls, mjb, idx, dev, ctl, gsd, mgd, op, push, wd,
           noise, rows, ev, flt, net):
    """Ticks ``k0 .. k0 + m - 1`` of a call, one block: its scratch, tick record and events
    start afresh (``ls[LS_EVENTS]`` then counts this block's).  The scratch is allocated
    here, not once per call and passed in: 2-3 % slower then in paired runs of
    benchmarks/loop.py (likely: the compiler no longer knows that the work arrays alias
    nothing)."""
    sc = scratch()
    tk = np.zeros(TK_SIZE)
    ls[LS_EVENTS] = 0.0
    ls[LS_DROPPED] = 0.0
    t = ls[LS_TIME]
    warn = mjb[10]
    every = int(lp[LP_COMMAND_EVERY])
    for k in range(k0, k0 + m):
        ccall(fn[F_STEP1], (m_addr, d_addr))
        tick = int(ls[LS_TICK])
        t0 = _tick_clock(fn, lp, sc[20])  # the controller's time: sense .. drives
        sense(t, lp, ls, mjb, idx, dev, tk, sc, noise, ev, flt)
        control(t, t0, fn, lp, ls, mjb, idx, dev, ctl, gsd, mgd, tk, sc, ev, tick % every == 0,
                wd, flt, net)
        guard(t, lp, ls, wd, tk, ev, flt)
        actuate(k, t, fn, m_addr, d_addr, lp, ls, mjb, idx, dev, op, push, tk, sc, ev, t0,
                flt)
        record(fn, lp, ls, mjb, idx, ctl, tk, sc, rows[k], net)
        ccall(fn[F_STEP2], (m_addr, d_addr))
        t = t + lp[LP_DT]  # what mj_step2 does to d.time
        _mujoco_warnings(t, ls, warn, ev)
        ls[LS_TICK] = tick + 1
        ls[LS_TIME] = t


# -- one tick in two halves, for a controller called from Python between them -------------------
# (twin.controllers.interface; TeleopLoop.begin_tick / end_tick).  The built-in path is
# run_blocks above, unchanged; these run the same five steps with the same functions.
# Slots of the exchange array ``xio`` (float64), what survives from one half to the other:
XIO_T = 0  # 16: the master's pose estimate (4x4, row-major), logged by record
XIO_T_CMD = 16  # 16: the slave's pose command in its base frame {0}
XIO_WRENCH = 32  # 6: the F/T reading as it arrives at the master (wrench_at_master), or 0
XIO_T0 = 38  # the tick clock at the tick's start: the controller time includes Python
XIO_SIZE = 39


@njit
def tick_open(fn, m_addr, d_addr, lp, ls, mjb, idx, dev, ctl, gsd, mgd, wd, noise, ev, flt,
              tk, xio, net):
    """``mj_step1``, sense and the built-in control of the next tick; ``tk`` and ``xio``
    then hold what a controller of either side sees (docs/teleop.md, Your controller) and
    the built-in commands, which :func:`tick_close` applies unless Python replaced them.
    With a controller of the slave's own, the built-in slave keeps tracking the same pose
    command: its torques are the hold the safety layer falls back on."""
    _open(scratch(), fn, m_addr, d_addr, lp, ls, mjb, idx, dev, ctl, gsd, mgd, wd, noise, ev,
          flt, tk, xio, net)


@njit
def _open(sc, fn, m_addr, d_addr, lp, ls, mjb, idx, dev, ctl, gsd, mgd, wd, noise, ev, flt, tk,
          xio, net):
    """:func:`tick_open` with the block's scratch ``sc``."""
    ccall(fn[F_STEP1], (m_addr, d_addr))
    t = ls[LS_TIME]
    tick = int(ls[LS_TICK])
    t0 = _tick_clock(fn, lp, sc[20])
    sense(t, lp, ls, mjb, idx, dev, tk, sc, noise, ev, flt)
    control(t, t0, fn, lp, ls, mjb, idx, dev, ctl, gsd, mgd, tk, sc, ev,
            tick % int(lp[LP_COMMAND_EVERY]) == 0, wd, flt, net)
    T, T_cmd = sc[6], sc[10]
    for i in range(4):
        for j in range(4):
            xio[XIO_T + 4 * i + j] = T[i, j]
            xio[XIO_T_CMD + 4 * i + j] = T_cmd[i, j]
    w_B = sc[7]  # the wrench the master holds, as control() gives the renderer
    for i in range(6):
        xio[XIO_WRENCH + i] = w_B[i] if tk[TK_NET_HAVE] != 0.0 else 0.0
    xio[XIO_T0] = t0


@njit
def tick_close(k, fn, m_addr, d_addr, lp, ls, mjb, idx, dev, ctl, op, push, wd, rows, ev, flt,
               tk, xio, net):
    """Guard, actuate, record (row ``k`` of ``rows``, tick ``k`` of the block's ``op`` and
    ``push``) and ``mj_step2`` of the tick :func:`tick_open` began."""
    _close(scratch(), k, fn, m_addr, d_addr, lp, ls, mjb, idx, dev, ctl, op, push, wd, rows, ev,
           flt, tk, xio, net)


@njit
def _close(sc, k, fn, m_addr, d_addr, lp, ls, mjb, idx, dev, ctl, op, push, wd, rows, ev, flt, tk,
           xio, net):
    """:func:`tick_close` with the block's scratch ``sc``."""
    t = ls[LS_TIME]
    T, T_cmd = sc[6], sc[10]
    for i in range(4):
        for j in range(4):
            T[i, j] = xio[XIO_T + 4 * i + j]
            T_cmd[i, j] = xio[XIO_T_CMD + 4 * i + j]
    guard(t, lp, ls, wd, tk, ev, flt)
    actuate(k, t, fn, m_addr, d_addr, lp, ls, mjb, idx, dev, op, push, tk, sc, ev,
            xio[XIO_T0], flt)
    record(fn, lp, ls, mjb, idx, ctl, tk, sc, rows[k], net)
    ccall(fn[F_STEP2], (m_addr, d_addr))
    t = t + lp[LP_DT]
    _mujoco_warnings(t, ls, mjb[10], ev)
    ls[LS_TICK] = ls[LS_TICK] + 1.0
    ls[LS_TIME] = t


@njit
def tick_close_open(k, fn, m_addr, d_addr, lp, ls, mjb, idx, dev, ctl, gsd, mgd, op, push, wd,
                    noise, rows, ev, flt, tk, xio, net):
    """:func:`tick_close` of this tick and :func:`tick_open` of the next in one call (one
    dispatch from Python instead of two, within a block; one scratch)."""
    sc = scratch()
    _close(sc, k, fn, m_addr, d_addr, lp, ls, mjb, idx, dev, ctl, op, push, wd, rows, ev, flt,
           tk, xio, net)
    _open(sc, fn, m_addr, d_addr, lp, ls, mjb, idx, dev, ctl, gsd, mgd, wd, noise, ev, flt, tk,
          xio, net)


# -- compiled controllers of the user's own, called inside the block -----------------------------
# (twin.controllers.compiled: C callbacks by address).  The same tick as tick_open, the
# commands of TeleopLoop.ask / _set_commands, and tick_close, without returning to Python.
@njit
def _user_status(t, ls, ev, side, status):
    """Events at the first failing tick of a run and at the first good one after it."""
    failing = status != 1
    code = status
    if status == 0:  # a raise: numba hands each one's exception on, in order
        code = -1.0 - ls[LS_USER_RAISES]
        ls[LS_USER_RAISES] += 1.0
    if failing != (ls[LS_USER_FAILING + side] != 0.0):
        if failing:
            _event(ev, ls, t, EV_CONTROLLER_FAILED, side, code)
        else:
            _event(ev, ls, t, EV_CONTROLLER_OK, side, 0)
    ls[LS_USER_FAILING + side] = 1.0 if failing else 0.0
    return not failing


@njit
def ask_compiled(fn, lp, ls, tk, xio, wd, ev, kt, uf, ub, ts):
    """The compiled controllers' commands into ``tk`` (``uf``: their callbacks' addresses,
    0 for a side of the built-in's; ``ub``: their observation and output buffers), checked
    as the Python path checks them (TeleopLoop._set_commands)."""
    t = tk[TK_T]
    if tk[TK_RAISED] != 0.0:  # an injected controller-exception: nobody is asked
        failed = False
    else:
        failed = False
        if uf[0] != 0:
            counts, wrench, out = ub[0], ub[1], ub[2]
            for i in range(7):
                counts[i] = tk[TK_COUNTS + i]
            for i in range(6):
                wrench[i] = xio[XIO_WRENCH + i]
            st = ccall_i64(uf[0], (t, counts.ctypes.data, wrench.ctypes.data, out.ctypes.data))
            if _user_status(t, ls, ev, 0, st):
                if tk[TK_HELD] != 0.0:  # the reading was rejected: torques off, as built in
                    for i in range(7):
                        tk[TK_TAU + i] = 0.0
                else:  # an injected master-tau-nan (control() wrote NaN) reaches yours too
                    nan = not _all_finite(tk[TK_TAU:TK_TAU + 7])
                    for i in range(7):
                        tk[TK_TAU + i] = math.nan if nan else out[i] * kt[i]
            else:
                failed = True
                for i in range(7):
                    tk[TK_TAU + i] = 0.0
        if uf[1] != 0 and wd[0] == 0.0:  # tripped: the safety layer holds the slave
            T, q, ft, out = ub[3], ub[4], ub[5], ub[6]
            for i in range(16):
                T[i] = xio[XIO_T_CMD + i]
            for i in range(6):
                q[i] = tk[TK_QS + i]
                ft[i] = tk[TK_FT + i]
            st = ccall_i64(uf[1], (t, T.ctypes.data, q.ctypes.data, ft.ctypes.data,
                                   out.ctypes.data))
            if _user_status(t, ls, ev, 1, st):
                for i in range(6):
                    tk[TK_TAU_S + i] = out[i]
            else:  # the built-in slave's torques stay: they hold its last good command
                failed = True
    if failed:
        tk[TK_PRODUCED] = 0.0
        tk[TK_RAISED] = 1.0
    elif lp[LP_DEADLINE] > 0.0 and tk[TK_PRODUCED] != 0.0:
        if _since(fn, lp, ts, xio[XIO_T0]) > lp[LP_DEADLINE]:  # ts: the block's scratch
            tk[TK_PRODUCED] = 0.0  # your controller made the tick miss its deadline


@njit(nogil=True)
def run_block_user(n, fn, m_addr, d_addr, lp, ls, mjb, idx, dev, ctl, gsd, mgd, op, push, wd,
                   noise, rows, ev, flt, net, tk, xio, uf, ub):
    """One block of :func:`run_blocks` with the compiled controllers ``uf`` (see
    :func:`ask_compiled`) called on each tick between its halves."""
    ls[LS_EVENTS] = 0.0
    ls[LS_DROPPED] = 0.0
    ls[LS_USER_RAISES] = 0.0
    kt = dev[3]
    sc = scratch()  # once per block (of its state only control's memo outlives a tick)
    for k in range(n):
        _open(sc, fn, m_addr, d_addr, lp, ls, mjb, idx, dev, ctl, gsd, mgd, wd, noise, ev, flt,
              tk, xio, net)
        ask_compiled(fn, lp, ls, tk, xio, wd, ev, kt, uf, ub, sc[20])
        _close(sc, k, fn, m_addr, d_addr, lp, ls, mjb, idx, dev, ctl, op, push, wd, rows, ev,
               flt, tk, xio, net)
    return n

