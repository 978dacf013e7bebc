"""Replay metrics of a teleoperation run, computed from its MCAP log alone (no simulator)."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np

from twin.kinematics import matrix_to_rpy, quat_to_matrix, quat_xyzw_to_wxyz

from . import axes
from .tare import tare_end, tared

# Thresholds (SI), also written into metrics.json.
JUMP_THRESHOLD = 0.005  # m between consecutive /slave/pose_ref samples (5 m/s at 1 kHz)
BRANCH_THRESHOLD = 0.2  # rad between consecutive /slave/joint_state samples
LAG_MAX = 0.200  # s, cross-correlation search window 0..LAG_MAX
LAG_MIN_MOTION = 0.002  # m, std of the commanded axis for it to count in the lag
PATTERN_TOL = 0.05  # near-zero <= 5 % of loaded, loaded equal within 5 %
CONTACT_FORCE_MIN = 2.0  # N of sensed force for a sample to count as contact
MASTER_SPEED_BOUND = 5.0  # rad/s, master joint speed bound for "stable"
PUSH_START = 1.0  # s, first push of the force-feedback scenario
# Thesis pattern of the force-feedback pushes (indices 0..6 = A1..A7).
PUSH_PATTERN = (
    ("x", (1, 2, 4, 5), (0, 3, 6)),
    ("y", (0, 3), (1, 2, 4, 5, 6)),
    ("z", (1, 2, 4, 5), (0, 3, 6)),
)


def _f(x) -> float | None:
    """A JSON-friendly float (None for NaN/inf)."""
    x = float(x)
    return x if math.isfinite(x) else None


def _series(run, topic):
    if topic not in run.topics:
        return None
    s = run.series(topic)
    return s if len(s.get("t", ())) else None


def _align(a, b):
    """Indices of the samples of series a and b that share a log time."""
    ta = np.round(a["t"] * 1e9).astype(np.int64)
    tb = np.round(b["t"] * 1e9).astype(np.int64)
    _, ia, ib = np.intersect1d(ta, tb, assume_unique=False, return_indices=True)
    return ia, ib


def _rms(x, axis=0):
    return np.sqrt(np.nanmean(np.square(x), axis=axis))


def rotations(quat_xyzw) -> np.ndarray:
    """(N, 4) x, y, z, w quaternions -> (N, 3, 3) rotation matrices."""
    return quat_to_matrix(quat_xyzw_to_wxyz(quat_xyzw))


def wrap(a):
    """Angles to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def lag_xcorr(cmd, act, dt, max_lag=LAG_MAX):
    """Shift (s) in 0..max_lag maximising the normalised correlation of cmd(t) and
    act(t + shift), both minus their means over the overlap.

    The overlap sums come from cumulative sums and the products ``sum a[i] b[i + k]`` of
    every shift from one FFT, on the series centred on their overall means (which leaves
    each shift's correlation unchanged and keeps the sums free of cancellation)."""
    a = np.ascontiguousarray(cmd, dtype=float) - float(np.mean(cmd))
    b = np.ascontiguousarray(act, dtype=float) - float(np.mean(act))
    n = len(a)
    ca, cb = np.concatenate(([0.0], np.cumsum(a))), np.concatenate(([0.0], np.cumsum(b)))
    ca2 = np.concatenate(([0.0], np.cumsum(a * a)))
    cb2 = np.concatenate(([0.0], np.cumsum(b * b)))
    size = 1 << (2 * n - 1).bit_length()
    ab = np.fft.irfft(np.fft.rfft(b, size) * np.conj(np.fft.rfft(a, size)), size)
    best, best_k = -np.inf, 0
    for k in range(min(round(max_lag / dt), n - 2) + 1):
        m = n - k
        sa, sb = ca[m], cb[n] - cb[k]
        va = ca2[m] - sa * sa / m
        vb = (cb2[n] - cb2[k]) - sb * sb / m
        den = math.sqrt(max(va, 0.0) * max(vb, 0.0))
        if den == 0:
            continue
        r = (float(ab[k]) - sa * sb / m) / den
        if r > best:
            best, best_k = r, k
    return best_k * dt, best


def _at_limit(lag_ms) -> bool:
    """Whether a lag (ms) is the edge of the search: the true lag is then at least that."""
    return bool(lag_ms is not None and lag_ms >= LAG_MAX * 1e3 - 1e-6)


def _lags(cmd, act, dt) -> dict:
    """Per position axis that moves (commanded std >= LAG_MIN_MOTION): the lag of act
    behind cmd (ms), its correlation and whether the search hit its limit."""
    out = {}
    for i, ax in enumerate("xyz"):
        if np.std(cmd[:, i]) >= LAG_MIN_MOTION:
            lag, r = lag_xcorr(cmd[:, i], act[:, i], dt)
            out[ax] = {"lag_ms": _f(round(lag * 1e3, 6)), "correlation": _f(r),
                       "at_search_limit": _at_limit(lag * 1e3)}
    return out


def _median_lag(lags: dict):
    return float(np.median([v["lag_ms"] for v in lags.values()])) if lags else None


def tracking(run) -> dict | None:
    """Actual /slave/pose against the mapped master /slave/pose_cmd."""
    cmd, act = _series(run, "/slave/pose_cmd"), _series(run, "/slave/pose")
    if cmd is None or act is None:
        return None
    ic, ia = _align(cmd, act)
    if len(ic) < 2:
        return None
    t = cmd["t"][ic]
    pc, pa = cmd["pose.position"][ic], act["pose.position"][ia]
    Rc, Ra = rotations(cmd["pose.orientation"][ic]), rotations(act["pose.orientation"][ia])
    e_pos = pa - pc
    R_err = np.swapaxes(Rc, -1, -2) @ Ra
    cos_a = np.clip((np.trace(R_err, axis1=-2, axis2=-1) - 1) / 2, -1.0, 1.0)
    ang = np.degrees(np.arccos(cos_a))
    rpy_c, rpy_a = matrix_to_rpy(Rc), matrix_to_rpy(Ra)
    e_rpy = np.degrees(wrap(rpy_a - rpy_c))
    dt = float(np.median(np.diff(t)))
    lags = _lags(pc, pa, dt)
    lag_med = _median_lag(lags)
    ref = _series(run, "/slave/pose_ref")
    split = None
    if ref is not None:
        ir = _align(cmd, ref)[1]
        if len(ir) == len(ic) and np.array_equal(ref["t"][ir], t):
            pr = ref["pose.position"][ir]
            split = {"smoothing": _lags(pc, pr, dt), "controller": _lags(pr, pa, dt)}
    rms = _rms(e_pos)
    out = {
        "samples": len(t),
        "position_rms_m": {ax: _f(rms[i]) for i, ax in enumerate("xyz")},
        "position_rms_total_m": _f(np.sqrt(np.nanmean(np.sum(e_pos**2, axis=1)))),
        "position_max_m": _f(np.nanmax(np.linalg.norm(e_pos, axis=1))),
        "orientation_rms_deg": _f(_rms(ang)),
        "orientation_max_deg": _f(np.nanmax(ang)),
        "rpy_rms_deg": {k: _f(v) for k, v in zip(("roll", "pitch", "yaw"), _rms(e_rpy),
                                                   strict=True)},
        "lag_per_axis": lags,
        "lag_ms": _f(lag_med) if lag_med is not None else None,
        "lag_at_search_limit": _at_limit(lag_med),
        "lag_search_max_ms": LAG_MAX * 1e3,
        "lag_method": "normalised cross-correlation of positions minus means, 0..200 ms, "
                      f"median over axes with std >= {LAG_MIN_MOTION} m",
    }
    if split is not None:  # pose_ref: the smoothing's lag (cmd -> ref), the PD's (ref -> act)
        for part, lg in split.items():
            med = _median_lag(lg)
            out[f"lag_{part}"] = {"per_axis": lg, "lag_ms": _f(med) if med is not None else None,
                                  "at_search_limit": _at_limit(med)}
    # For plotting: continuous angles (no +-180 deg flips), the actual ones next to the cmd.
    rpy_c_plot = np.unwrap(rpy_c, axis=0)
    rpy_a_plot = rpy_c_plot + wrap(rpy_a - rpy_c)
    arrays = {"t": t, "p_cmd": pc, "p_act": pa, "rpy_cmd": np.degrees(rpy_c_plot),
              "rpy_act": np.degrees(rpy_a_plot), "e_pos": e_pos, "e_rpy": e_rpy, "e_ang": ang}
    if split is not None:
        rpy_r = matrix_to_rpy(rotations(ref["pose.orientation"][ir]))
        arrays["p_ref"] = pr
        arrays["rpy_ref"] = np.degrees(rpy_c_plot + wrap(rpy_r - rpy_c))
    return out, arrays


def jumps(run, threshold=JUMP_THRESHOLD) -> dict | None:
    ref = _series(run, "/slave/pose_ref")
    if ref is None:
        return None
    step = np.linalg.norm(np.diff(ref["pose.position"], axis=0), axis=1)
    return {"count": int(np.sum(step > threshold)), "threshold_m": threshold,
            "max_step_m": _f(np.nanmax(step)) if len(step) else 0.0}


def branch_switches(run, threshold=BRANCH_THRESHOLD) -> dict | None:
    js = _series(run, "/slave/joint_state")
    if js is None:
        return None
    dq = np.abs(np.diff(js["position"], axis=0))
    return {"count": int(np.sum(np.any(dq > threshold, axis=1))), "threshold_rad": threshold,
            "max_step_rad": _f(np.nanmax(dq)) if len(dq) else 0.0}


def push_windows(params: dict) -> list[tuple[float, float]]:
    """Hold windows [start, end] (s) of the three force-feedback pushes."""
    ramp, hold, rest = float(params["ramp"]), float(params["hold"]), float(params["rest"])
    period = 2 * ramp + hold + rest
    return [(PUSH_START + k * period + ramp, PUSH_START + k * period + ramp + hold)
            for k in range(3)]


def _ft(run, tare: dict):
    """/slave/wrench with the samples before the tare dropped (None without the topic)."""
    ft = _series(run, "/slave/wrench")
    if ft is None:
        return None
    m = tared(ft["t"], tare["t_s"])
    return {k: v[m] for k, v in ft.items()} if m.any() else None


def sensor_mapping(run, ft, windows=None) -> dict | None:
    """The sensor-to-master axis mapping of the run (``twin.report.axes``): the code's
    product on the mean tool orientation (over ``windows``, else, or when the run ends
    before them, over the run), checked against
    the log by the rotation fitted from sensed to rendered force over the samples above
    CONTACT_FORCE_MIN."""
    pose, wc = _series(run, "/slave/pose"), _series(run, "/master/wrench_cmd")
    if pose is None:
        return None
    sel = np.ones(len(pose["t"]), bool)
    if windows:
        sel = np.any([(pose["t"] >= a) & (pose["t"] <= b) for a, b in windows], axis=0)
        if not sel.any():  # a run that ends before its first push: the whole run's mean
            sel[:] = True
    if not sel.any():
        return None
    R = rotations(pose["pose.orientation"][sel]).mean(axis=0)
    U, _, Vt = np.linalg.svd(R)  # the mean of rotations, projected back onto SO(3)
    fs = fm = None
    if ft is not None and wc is not None:
        i, j = _align(ft, wc)
        fs, fm = ft["force"][i], wc["force"][j]
        loud = np.linalg.norm(fs, axis=1) > CONTACT_FORCE_MIN
        fs, fm = fs[loud], fm[loud]
    out = axes.mapping(U @ Vt, fs, fm)
    if "fitted_vs_formula_deg" in out:
        out["fitted_vs_formula_deg"] = _f(out["fitted_vs_formula_deg"])
        out["fitted_scale"] = _f(out["fitted_scale"])
    return out


def force_feedback(run, params: dict, tare: dict) -> dict | None:
    mot = _series(run, "/master/motors")
    if mot is None:
        return None
    t, cur = mot["t"], mot["current"]
    wc = _series(run, "/master/wrench_cmd")
    ft = _ft(run, tare)
    windows = push_windows(params)
    amap = sensor_mapping(run, ft, windows)
    P = np.array(amap["permutation"]) if amap else None
    pushes = []
    for k, ((axis, loaded, near), (a, b)) in enumerate(zip(PUSH_PATTERN, windows, strict=True)):
        m = (t >= a) & (t <= b) & tared(t, tare["t_s"])
        entry = {"push": k + 1, "master_axis": axis, "hold_s": [a, b], "samples": int(m.sum()),
                 "loaded": [f"A{i + 1}" for i in loaded], "near_zero": [f"A{i + 1}" for i in near]}
        if P is not None:
            name, _, sign = axes.sensor_name(P, "xyz".index(axis))
            entry["sensor_axis"] = f"{'+' if sign > 0 else '-'}{name}"
        if not m.any():
            entry.update(mean_abs_current_A=None, mean_current_A=None,
                         near_zero_over_loaded=None, loaded_spread=None, passed=None,
                         note="hold not in the log: not evaluated")
            pushes.append(entry)
            continue
        signed = np.nanmean(cur[m], axis=0)
        mean = np.nanmean(np.abs(cur[m]), axis=0)
        lo = mean[list(loaded)]
        ratio = float(np.max(mean[list(near)]) / np.min(lo)) if np.min(lo) > 0 else math.inf
        spread = float(np.max(lo) / np.min(lo) - 1) if np.min(lo) > 0 else math.inf
        entry["mean_abs_current_A"] = {f"A{i + 1}": _f(v) for i, v in enumerate(mean)}
        entry["mean_current_A"] = {f"A{i + 1}": _f(v) for i, v in enumerate(signed)}
        entry["near_zero_over_loaded"] = _f(ratio)
        entry["loaded_spread"] = _f(spread)
        if len(loaded) == 4:  # the two five-bars separately: (A2, A3) and (A5, A6)
            entry["pair_spread"] = {
                "A2/A3": _f(max(mean[1], mean[2]) / min(mean[1], mean[2]) - 1),
                "A5/A6": _f(max(mean[4], mean[5]) / min(mean[4], mean[5]) - 1)}
        entry["near_zero_ok"] = bool(ratio <= PATTERN_TOL)
        entry["loaded_equal_ok"] = bool(spread <= PATTERN_TOL)
        entry["passed"] = entry["near_zero_ok"] and entry["loaded_equal_ok"]
        if ft is not None:
            mf = (ft["t"] >= a) & (ft["t"] <= b)
            if mf.any():
                entry["sensed_force_N"] = [_f(v) for v in np.nanmean(ft["force"][mf], axis=0)]
                entry["sensed_torque_Nm"] = [_f(v) for v in np.nanmean(ft["torque"][mf], 0)]
        if wc is not None:
            mw = (wc["t"] >= a) & (wc["t"] <= b)
            if mw.any():
                entry["rendered_force_N"] = [_f(v) for v in np.nanmean(wc["force"][mw], axis=0)]
                entry["rendered_torque_Nm"] = [_f(v) for v in np.nanmean(wc["torque"][mw], 0)]
        pushes.append(entry)
    verdicts = [p["passed"] for p in pushes]  # None: the push is not in the log
    passed = None if None in verdicts else all(verdicts)
    return {"tolerance": PATTERN_TOL, "pushes": pushes, "sensor_to_master": amap,
            "passed": passed}


def contact(run, params: dict, tare: dict) -> dict | None:
    pose = _series(run, "/slave/pose")
    if pose is None or "table_height" not in params:
        return None
    h = float(params["table_height"])
    zmin = float(np.nanmin(pose["pose.position"][:, 2]))
    out = {"table_height_m": h, "min_tool_z_m": zmin, "penetration_m": max(0.0, h - zmin)}
    cmd = _series(run, "/slave/pose_cmd")
    if cmd is not None:  # how deep the operator pressed: the PD's stiffness sets the rest
        out["commanded_depth_m"] = _f(max(0.0, h - float(np.nanmin(cmd["pose.position"][:, 2]))))
    ft, wc = _ft(run, tare), _series(run, "/master/wrench_cmd")
    if ft is not None and wc is not None:
        i, j = _align(ft, wc)
        fs = np.linalg.norm(ft["force"][i], axis=1)
        fr = np.linalg.norm(wc["force"][j], axis=1)
        m = fs > CONTACT_FORCE_MIN
        out["contact_threshold_N"] = CONTACT_FORCE_MIN
        out["contact_samples"] = int(m.sum())
        out["contact_duration_s"] = _f(m.sum() * np.median(np.diff(ft["t"]))) if m.any() else 0.0
        out["sensed_force_max_N"] = _f(np.nanmax(fs))
        out["rendered_force_max_N"] = _f(np.nanmax(fr))
        if m.any():
            out["sensed_force_mean_N"] = _f(np.nanmean(fs[m]))
            out["rendered_force_mean_N"] = _f(np.nanmean(fr[m]))
            out["rendered_over_sensed"] = _f(np.nanmean(fr[m]) / np.nanmean(fs[m]))
        else:
            out["rendered_over_sensed"] = None
        out["force_scale"] = _f(params.get("force_scale", math.nan))
        # the mapping only (no fit: a press along one axis leaves the rotation about it open)
        out["sensor_to_master"] = sensor_mapping(run, None)
    js = _series(run, "/master/joint_state")
    errors = sum(1 for _, lvl, _ in run.events() if lvl == "error")
    if js is not None:
        vmax = float(np.nanmax(np.abs(js["velocity"])))
        out["master_speed_max_rad_s"] = _f(vmax)
        out["master_speed_bound_rad_s"] = MASTER_SPEED_BOUND
        out["master_stable"] = bool(math.isfinite(vmax) and vmax <= MASTER_SPEED_BOUND
                                    and errors == 0)
    return out


def _resolution(res) -> str:
    """``exact``, or the quantum of ``twin run``'s rounding (twin.log.resolution)."""
    if res is None or res.lossless:
        return "exact"
    return f"{res.quantum:.3g} SI units (quantum; time, counts, voltages exact)"


def common(run) -> dict:
    meta = run.metadata.get("scenario", {}) or {}
    end = run.metadata.get("run_end") or {}
    events = run.events()
    clo = _series(run, "/closure")
    return {
        "scenario": meta.get("scenario"),
        "seed": meta.get("seed"),
        "parameters": meta.get("parameters", {}),
        "status": end.get("status", run.status),
        "complete": bool(run.complete),
        # a truncated log (killed writer, cut file): the metrics are those of what is there
        "truncated": bool(getattr(run, "truncated", False)),
        "notice": getattr(run, "notice", lambda: None)(),
        # how finely the log kept the rows the figures are made of (docs/logging.md)
        "log_resolution": _resolution(getattr(run, "resolution", None)),
        "t_start_s": _f(run.t_start) if run.t_start is not None else None,
        "t_end_s": _f(run.t_end) if run.t_end is not None else None,
        "closure_violation_max_m": _f(np.nanmax(clo["violation_max"])) if clo else None,
        "events": {"count": len(events), "by_level": dict(Counter(lvl for _, lvl, _ in events))},
    }


def ft_tare(run) -> dict | None:
    """The tare of the F/T sensor (``twin.report.tare``) and how many /slave/wrench samples
    before it every metric leaves out; None without the topic."""
    ft = _series(run, "/slave/wrench")
    if ft is None:
        return None
    tare = tare_end(run)
    before = ~tared(ft["t"], tare["t_s"])
    tare["excluded_samples"] = int(before.sum())
    tare["untared_force_mean_N"] = (_f(np.nanmean(np.linalg.norm(ft["force"][before], axis=1)))
                                    if before.any() else None)
    tare["t_s"] = _f(tare["t_s"])
    return tare


def compute(run) -> tuple[dict, dict]:
    """All metrics of ``run`` (a ``twin.log.Run``) and the arrays the plots need."""
    m = common(run)
    params = m["parameters"] or {}
    m["ft_tare"] = ft_tare(run)
    tare = m["ft_tare"] or {"t_s": -math.inf}
    arrays = {}
    tr = tracking(run)
    if tr is not None:
        m["tracking"], arrays["tracking"] = tr
    m["jumps"] = jumps(run)
    m["branch_switches"] = branch_switches(run)
    if m["scenario"] == "force-feedback":
        m["force_feedback"] = force_feedback(run, params, tare)
    if m["scenario"] == "contact":
        m["contact"] = contact(run, params, tare)
    from . import network  # the section of a run through the channel (issue 11)

    net = network.compute(run, params, m["scenario"])
    if net is not None:
        m["network"], arrays["network"] = net
    m["thresholds"] = {"jump_m": JUMP_THRESHOLD, "branch_rad": BRANCH_THRESHOLD,
                       "lag_search_s": LAG_MAX, "pattern_tol": PATTERN_TOL}
    return m, arrays
