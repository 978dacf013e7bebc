"""Replay of a logged run in the teleoperation scene: no simulation, only kinematics.

:class:`Replay` reads the MCAP log, rebuilds the scene the run used (the contact scenario's
table height from ``metadata["scenario"]["parameters"]``) and, for a time ``t``, puts the
logged state into ``mjData``: the master's motor angles (``/master/joint_state``, loops
closed analytically by ``MasterSim.set_motor_angles``) and the slave's joint angles
(``/slave/joint_state``), then ``mj_forward``.  ``mj_step`` is never called, so what is
drawn is what was logged, sample for sample (the latest sample at or before ``t``).  The
F/T reading is not given before the sensor's tare ends (``t_tare``, the report's rule,
:func:`twin.report.tare.tare_end`): until then it reads the tool's weight.  A
truncated log (a killed run) is replayed up to where it ends, with a
``twin.log.reader.LogTruncatedWarning`` saying so; a damaged one raises ``LogError``.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

MASTER_JOINTS = "/master/joint_state"
SLAVE_JOINTS = "/slave/joint_state"
MASTER_FORCE = "/master/wrench_cmd"
SLAVE_FORCE = "/slave/wrench"


class ReplayError(ValueError):
    """The log cannot be replayed (missing topic, empty series)."""


@dataclass
class Forces:
    """World-frame force arrows of one frame: (origin, force in N) or None without a log."""

    master: tuple[np.ndarray, np.ndarray] | None
    slave: tuple[np.ndarray, np.ndarray] | None


def _latest(t_samples: np.ndarray, t: float) -> int:
    """Index of the latest sample at or before ``t`` (the first one if ``t`` precedes it)."""
    i = int(np.searchsorted(t_samples, t + 1e-12, side="right")) - 1
    return min(max(i, 0), len(t_samples) - 1)


class Replay:
    """A run log bound to a rebuilt scene.

    Attributes:
        run: the :class:`twin.log.Run`; scene: the :class:`twin.sim.scene.Scene`.
        t_start, t_end: the time span of the joint-state logs (s).
        t_tare: the first tared ``/slave/wrench`` sample's time (s).
    """

    def __init__(self, mcap_path):
        from twin.log.reader import LogError, LogTruncatedWarning, read_run
        from twin.report.tare import tare_end
        from twin.sim.scene import Scene, TableSpec

        self.path = Path(mcap_path)
        run = read_run(self.path)  # LogError: damaged, or cut before its tick channel
        run.rows()  # LogError: a block that does not decode
        self.run = run
        missing = [t for t in (MASTER_JOINTS, SLAVE_JOINTS) if t not in run.topics]
        if missing:
            raise ReplayError(f"{self.path}: the log has no {' and no '.join(missing)} "
                              f"topic (the replay needs both joint states)")
        #: one line when the log is truncated (also a LogTruncatedWarning), else None
        self.notice = run.notice()
        ms, ss = run.series(MASTER_JOINTS), run.series(SLAVE_JOINTS)
        if len(ms["t"]) == 0 or len(ss["t"]) == 0:
            if self.notice is not None:
                raise LogError(f"{self.path}: {self.notice}: nothing to replay")
            raise ReplayError(f"{self.path}: the joint-state topics have no messages")
        if self.notice is not None:
            warnings.warn(f"{self.path}: {self.notice}", LogTruncatedWarning, stacklevel=2)
        self._tm, self._qm = ms["t"], np.asarray(ms["position"], float)
        self._ts, self._qs = ss["t"], np.asarray(ss["position"], float)
        self._fm = self._force_series(MASTER_FORCE)
        self._fs = self._force_series(SLAVE_FORCE)
        scen = run.metadata.get("scenario", {})
        params = scen.get("parameters", {}) if isinstance(scen, dict) else {}
        self.parameters = dict(params) if isinstance(params, dict) else {}
        if "table_height" in self.parameters:
            self.scene = Scene.load(TableSpec(height=float(self.parameters["table_height"])))
        else:
            self.scene = Scene.load()
        self.t_start = float(min(self._tm[0], self._ts[0]))
        self.t_end = float(max(self._tm[-1], self._ts[-1]))
        self.t_tare = float(tare_end(run)["t_s"])

    def force_peaks(self) -> tuple[float, float]:
        """The largest logged master force and tared F/T reading (N; 0 without a log)."""
        peaks = []
        for series, t_min in ((self._fm, -np.inf), (self._fs, self.t_tare - 1e-9)):
            if series is None:
                peaks.append(0.0)
                continue
            f = np.linalg.norm(series[1][series[0] >= t_min], axis=1)
            f = f[np.isfinite(f)]
            peaks.append(float(f.max()) if len(f) else 0.0)
        return peaks[0], peaks[1]

    def _force_series(self, topic):
        if topic not in self.run.topics:
            return None
        s = self.run.series(topic)
        if len(s["t"]) == 0 or "force" not in s:
            return None
        return s["t"], np.asarray(s["force"], float)

    @property
    def model(self):
        return self.scene.model

    @property
    def data(self):
        return self.scene.data

    def camera_names(self) -> list[str]:
        import mujoco

        m = self.scene.model
        return [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(m.ncam)]

    def frame_times(self, fps: float) -> np.ndarray:
        """Frame times from ``t_start`` to ``t_end`` every ``1/fps`` s of simulated time."""
        n = int(np.floor((self.t_end - self.t_start) * fps + 1e-9)) + 1
        return self.t_start + np.arange(n) / fps

    def apply(self, t: float) -> tuple[int, int]:
        """Put the logged state at time ``t`` into ``scene.data`` (then ``mj_forward``).
        Returns the indices of the master and slave samples used."""
        sc = self.scene
        im, js = _latest(self._tm, t), _latest(self._ts, t)
        sc.data.qpos[sc.slave.qpos_adr] = self._qs[js]
        sc.data.qvel[sc.slave.dof_adr] = 0.0
        sc.data.time = t
        # Closes the master's loops analytically, zeroes qvel, then mj_forward (both robots).
        sc.master.set_motor_angles(self._qm[im])
        return im, js

    def forces(self, t: float) -> Forces:
        """The logged forces at ``t`` in the world frame, with their points of application:
        the master's rendered force (``/master/wrench_cmd``, base frame {B}) at the stylus
        site, the slave's F/T reading (``/slave/wrench``, sensor frame) at the tool site
        (None before ``t_tare``).  Call after :meth:`apply` (uses the current poses)."""
        sc, d = self.scene, self.scene.data
        master = slave = None
        if self._fm is not None:
            f = self._fm[1][_latest(self._fm[0], t)]
            if np.all(np.isfinite(f)):
                R = sc.master.T_world_base()[:3, :3]
                master = (d.site_xpos[sc.master.site_stylus].copy(), R @ f)
        if self._fs is not None and t >= self.t_tare - 1e-9:
            f = self._fs[1][_latest(self._fs[0], t)]
            if np.all(np.isfinite(f)):
                R = d.site_xmat[sc.slave.site_ft].reshape(3, 3)
                slave = (d.site_xpos[sc.slave.site_tool].copy(), R @ f)
        return Forces(master, slave)
