"""The two sides of the network in the compiled tick: what each sends, what it makes of what
it holds (``twin.network._kernels`` has the equations and the architectures' sources).

One tick, in order (``twin.teleop.kernel.control``):

1. :func:`slave_sense`: the slave's port wrench from its F/T reading; with ``direct``, its
   packet (the wrench) goes out now, before the master reads;
2. :func:`master_twist`, :func:`master_port`: the master's velocity, the packet it holds,
   the wrench to display (slave units, {0});
3. (the master renders) :func:`master_send`: its port's power from what it displays, its
   packet;
4. :func:`slave_port`: the packet the slave holds, its pose command; with ``wave`` and
   ``tdpa`` its packet goes out now (it depends on this tick's command), so the master reads
   it from the next tick on: one tick of the loop more than ``direct`` has.
5. :func:`slave_given`: the slave's port velocity when a pose command is given (``direct``).

``net`` is the tuple built by ``twin.teleop.loop.TeleopLoop``: (params, state, schedule at
the slave, schedule at the master, ring master->slave, ring slave->master, packet scratch,
then scratch 6-vectors a, b, c, d).
"""

from __future__ import annotations

import math

from twin._jit import njit
from twin.kinematics._mat3 import mat_view, pose_copy

from ._kernels import (
    ARCH_DIRECT,
    ARCH_TDPA,
    ARCH_WAVE,
    NP_A_VEL,
    NP_ARCH,
    NP_DEADBAND,
    NP_DT,
    NP_KF,
    NP_KM,
    NP_M_EVERY,
    NP_R2,
    NP_S_EVERY,
    NS_AGE,
    NS_ARR,
    NS_DISS,
    NS_E,
    NS_EIN_M,
    NS_EIN_S,
    NS_EOUT_M,
    NS_EOUT_S,
    NS_FM,
    NS_FS,
    NS_HAVE,
    NS_HELD_M,
    NS_HELD_S,
    NS_LAST_ARR,
    NS_PEND,
    NS_PEND_N,
    NS_SENT_M,
    NS_SENT_S,
    NS_STARTED,
    NS_TGIVEN,
    NS_TLAST,
    NS_TLAST_SET,
    NS_TM_PREV,
    NS_TSD,
    NS_UF,
    NS_VF,
    NS_WOUT_M,
    NS_WOUT_S,
    NS_WSENT_M,
    NS_WSENT_S,
    NS_XM,
    NS_XS,
    PM_E,
    PM_HOLD,
    PM_T,
    PM_TIME,
    PM_X,
    PS_E,
    PS_HAVE,
    PS_TIME,
    PS_W,
    dot6,
    drift_correction,
    drift_limit,
    held,
    integrate,
    limit_output,
    pose_error,
    send,
    twist_between,
    wave_master,
    wave_power,
    wave_receive,
    wave_slave,
    wdot,
)


@njit
def _mat(ns, slot):
    return mat_view(ns, slot, 4, 4)


@njit
def slave_sense(net, tick, t, sensing, w0):
    """The slave's port wrench ``F_s = -w0`` (the tared F/T reading at the tool point, in
    {0}; zero until the tare); ``direct`` sends it now."""
    np_, ns, row = net[0], net[1], net[6]
    for i in range(6):
        ns[NS_FS + i] = -w0[i] if sensing else 0.0
    if np_[NP_ARCH] == ARCH_DIRECT:
        row[PS_HAVE] = 1.0 if sensing else 0.0
        for i in range(6):
            row[PS_W + i] = w0[i] if sensing else 0.0
        row[PS_E] = 0.0
        row[PS_TIME] = t
        send(net[5], int(np_[NP_S_EVERY]), NS_SENT_S, ns, tick, row)


@njit
def master_twist(net, T_m):
    """The master port's twist: the rate of its mapped pose ``T_m`` since the last tick
    (low-pass filtered by ``NP_A_VEL``; 1: unfiltered, the port's energy then exactly
    ``F . dx``)."""
    np_, ns, raw = net[0], net[1], net[7]
    prev = _mat(ns, NS_TM_PREV)
    if ns[NS_STARTED] == 0.0:
        pose_copy(prev, T_m)
        ns[NS_STARTED] = 1.0
    twist_between(T_m, prev, np_[NP_DT], raw)
    a = np_[NP_A_VEL]
    for i in range(6):
        ns[NS_XM + i] += a * (raw[i] - ns[NS_XM + i])
    pose_copy(prev, T_m)


@njit
def master_port(net, tick, t, hold, w_disp):
    """The packet the master holds and the wrench it is to display, ``w_disp`` (slave units,
    {0}); returns whether there is one.  ``hold``: the master's own reading is not valid
    (it displays nothing)."""
    np_, ns, buf = net[0], net[1], net[5]
    arch = np_[NP_ARCH]
    h, new = held(net[3], ns, NS_SENT_S, NS_HELD_M, tick, int(np_[NP_S_EVERY]))
    ns[NS_ARR] = 1.0 if new else 0.0
    pkt = buf[h % buf.shape[0]]
    ns[NS_AGE] = t - pkt[PS_TIME] if h >= 0 else math.nan
    xd = ns[NS_XM:NS_XM + 6]
    have = False
    if arch == ARCH_WAVE:
        raw, v, F, u = net[7], net[8], net[9], net[10]
        for i in range(6):
            raw[i] = pkt[PS_W + i] if h >= 0 else 0.0
        wave_receive(np_, ns, NS_VF, raw, pkt[PS_E] if h >= 0 else 0.0, NS_WOUT_M, v)
        if hold:  # zero force, the wave reflected: a port that takes and gives nothing
            for i in range(6):
                F[i] = 0.0
                u[i] = v[i]
        else:
            wave_master(np_, xd, v, F, u)
            have = True
        for i in range(6):
            w_disp[i] = -F[i]
    else:
        have = h >= 0 and pkt[PS_HAVE] != 0.0
        for i in range(6):
            w_disp[i] = pkt[PS_W + i] if have else 0.0
        if arch == ARCH_TDPA and have and not hold:
            out = net[8]
            budget = pkt[PS_E] - ns[NS_EOUT_M]  # the slave's input energy, less ours out
            ns[NS_DISS] += limit_output(budget, dot6(w_disp, xd), np_[NP_DT], w_disp, xd,
                                        np_[NP_R2], out)
            for i in range(6):
                w_disp[i] = out[i]
    ns[NS_HAVE] = 1.0 if have else 0.0
    return have


@njit
def master_send(net, tick, t, hold, T_m, wcmd, R_map):
    """The master port's wrench and power from what it displays (``wcmd``, {B}, master
    units: scaled back by the renderer's force and moment scales and rotated into {0}), and
    its packet."""
    np_, ns, row = net[0], net[1], net[6]
    kf, km = np_[NP_KF], np_[NP_KM]
    for i in range(3):  # R_map wcmd, by hand: no array to allocate each tick
        f = R_map[i, 0] * wcmd[0] + R_map[i, 1] * wcmd[1] + R_map[i, 2] * wcmd[2]
        m = R_map[i, 0] * wcmd[3] + R_map[i, 1] * wcmd[4] + R_map[i, 2] * wcmd[5]
        ns[NS_FM + i] = -f / kf if kf > 0.0 else 0.0
        ns[NS_FM + 3 + i] = -m / km if km > 0.0 else 0.0
    dt = np_[NP_DT]
    p = dot6(ns[NS_FM:NS_FM + 6], ns[NS_XM:NS_XM + 6])
    ns[NS_E] += p * dt
    ns[NS_E + 1] += p * dt
    if p > 0.0:
        ns[NS_EIN_M] += p * dt
    else:
        ns[NS_EOUT_M] -= p * dt
    every = int(np_[NP_M_EVERY])
    if tick % every != 0:
        return
    arch = np_[NP_ARCH]
    row[PM_HOLD] = 1.0 if hold else 0.0
    for i in range(4):
        for j in range(4):
            row[PM_T + 4 * i + j] = T_m[i, j]
    if arch == ARCH_WAVE:
        u = net[10]
        ns[NS_WSENT_M] += wave_power(u) * every * dt  # held for ``every`` ticks there
        for i in range(6):
            row[PM_X + i] = u[i]
        row[PM_E] = ns[NS_WSENT_M]
    else:  # direct and tdpa: the slave takes the pose (PM_X unused)
        row[PM_E] = ns[NS_EIN_M]
    row[PM_TIME] = t
    send(net[4], every, NS_SENT_M, ns, tick, row)


@njit
def _slave_power(np_, ns):
    """The slave port's power this tick into the energies (observer; tdpa's in and out)."""
    p = dot6(ns[NS_FS:NS_FS + 6], ns[NS_XS:NS_XS + 6])
    dt = np_[NP_DT]
    ns[NS_E] -= p * dt
    ns[NS_E + 2] += p * dt
    if p > 0.0:
        ns[NS_EOUT_S] += p * dt
    else:
        ns[NS_EIN_S] -= p * dt


#: How much faster than the master tdpa's slave may replay the master's motion while it is
#: behind (after a late or lost packet), an ESTIMATE: 1.25, a quarter faster, so that a
#: 100 ms backlog is made up in 0.4 s at no more than 1.25 times the master's speed.
TDPA_CATCH_UP = 1.25


@njit
def slave_port(net, tick, t, tripped, T_cmd):
    """The packet the slave holds, and its pose command into ``T_cmd``; returns whether the
    slave holds (no packet yet, the master's reading not valid, or the watchdog tripped)."""
    np_, ns, buf = net[0], net[1], net[4]
    arch = np_[NP_ARCH]
    h, new = held(net[2], ns, NS_SENT_M, NS_HELD_S, tick, int(np_[NP_M_EVERY]))
    ns[NS_ARR + 1] = 1.0 if new else 0.0
    pkt = buf[h % buf.shape[0]]
    ns[NS_AGE + 1] = t - pkt[PM_TIME] if h >= 0 else math.nan
    hold = h < 0 or pkt[PM_HOLD] != 0.0 or tripped
    Tsd = _mat(ns, NS_TSD)
    F = ns[NS_FS:NS_FS + 6]
    dt = np_[NP_DT]
    if arch == ARCH_DIRECT:
        if h >= 0:
            for i in range(4):
                for j in range(4):
                    Tsd[i, j] = pkt[PM_T + 4 * i + j]
        pose_copy(T_cmd, Tsd)
        return hold
    T_goal = mat_view(pkt, PM_T, 4, 4)
    xd, c = net[7], net[8]
    row = net[6]
    if arch == ARCH_WAVE:
        raw, u = net[10], net[9]
        for i in range(6):
            raw[i] = pkt[PM_X + i] if h >= 0 else 0.0
        wave_receive(np_, ns, NS_UF, raw, pkt[PM_E] if h >= 0 else 0.0, NS_WOUT_S, u)
        if hold:  # a rigid port: no motion, the wave reflected
            for i in range(6):
                xd[i] = 0.0
                row[PS_W + i] = -u[i]
        else:
            wave_slave(np_, u, F, xd, row[PS_W:PS_W + 6])
            drift_correction(np_, T_goal, Tsd, F, c)
            for i in range(6):
                xd[i] += c[i]
        every = int(np_[NP_S_EVERY])
        if tick % every == 0:
            ns[NS_WSENT_S] += wave_power(row[PS_W:PS_W + 6]) * every * dt
        row[PS_HAVE] = 1.0
        row[PS_E] = ns[NS_WSENT_S]
    else:  # tdpa
        r2 = np_[NP_R2]
        Fc = net[10]  # what the controllers see of F_s: sensor noise is no energy flow
        small = math.sqrt(wdot(1.0 / r2, F, F)) < np_[NP_DEADBAND]
        for i in range(6):
            Fc[i] = 0.0 if small else F[i]
        new = ns[NS_ARR + 1] != 0.0
        T_last = _mat(ns, NS_TLAST)
        backlog = ns[NS_PEND:NS_PEND + 6]  # the master's motion still to make (per dt)
        if hold:
            for i in range(6):
                xd[i] = 0.0
                backlog[i] = 0.0  # motion while holding is dropped, not caught up at once
            ns[NS_PEND_N] = 0.0
        else:
            if new and ns[NS_TLAST_SET] != 0.0:
                # a played-out copy of the master's motion: each packet's motion since the
                # packet before joins the backlog with the time it took the master (the
                # packets' send times), and the backlog is played at the master's pace, up
                # to TDPA_CATCH_UP times faster while behind: a packet lost, dropped as late
                # or held for ticks neither loses nor repeats motion, a send period or a
                # loss burst makes no staircase, and jitter no stop-and-go
                moved = net[9]
                twist_between(T_goal, T_last, dt, moved)
                for i in range(6):
                    backlog[i] += moved[i]
                ns[NS_PEND_N] += max(1.0, math.floor((pkt[PM_TIME] - ns[NS_LAST_ARR]) / dt
                                                     + 0.5))
            n = ns[NS_PEND_N]
            # drift: what is off the master's pose beyond what is still to come
            pose_error(T_goal, Tsd, c)
            for i in range(6):
                c[i] -= backlog[i] * dt
            drift_limit(np_, Fc, c)
            if n > 0.0:
                f = min(1.0, TDPA_CATCH_UP / n)  # the share of the backlog played now
                for i in range(6):
                    c[i] += f * backlog[i]
                    backlog[i] -= f * backlog[i]
                ns[NS_PEND_N] = n - min(n, TDPA_CATCH_UP)
            budget = pkt[PM_E] - ns[NS_EOUT_S]  # the master's input energy, less ours out
            ns[NS_DISS + 1] += limit_output(budget, dot6(Fc, c), dt, c, Fc, 1.0 / r2, xd)
        if new and h >= 0:  # also while holding (its motion dropped)
            pose_copy(T_last, T_goal)
            ns[NS_TLAST_SET] = 1.0
            ns[NS_LAST_ARR] = pkt[PM_TIME]
        row[PS_HAVE] = 1.0
        for i in range(6):
            row[PS_W + i] = -Fc[i]
    for i in range(6):
        ns[NS_XS + i] = xd[i]
    if not hold:
        integrate(Tsd, xd, dt)
    pose_copy(T_cmd, Tsd)
    _slave_power(np_, ns)
    if arch == ARCH_TDPA:
        row[PS_E] = ns[NS_EIN_S]
    row[PS_TIME] = t
    send(net[5], int(np_[NP_S_EVERY]), NS_SENT_S, ns, tick, row)
    return hold


@njit
def slave_given(net, given):
    """``direct``: the slave's port velocity, the rate of its set-point (zero on a tick
    without a new one, ``given`` false), and the port's power."""
    np_, ns = net[0], net[1]
    if np_[NP_ARCH] != ARCH_DIRECT:
        return
    prev = _mat(ns, NS_TGIVEN)
    Tsd = _mat(ns, NS_TSD)
    if given:
        twist_between(Tsd, prev, np_[NP_DT], net[7])
        for i in range(6):
            ns[NS_XS + i] = net[7][i]
        pose_copy(prev, Tsd)
    else:
        for i in range(6):
            ns[NS_XS + i] = 0.0
    _slave_power(np_, ns)
