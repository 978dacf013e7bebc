"""The slave's wrist force/torque sensor (§6.2, §6.2.2): range, noise, bias, tare.

Input: the simulator's raw wrench at the sensor site, in the site frame, as MuJoCo's
``force``/``torque`` sensors give it (``twin.sim`` slave binding): the wrench the arm (the
sensor's parent body) exerts on the tool subtree, torque about the site origin.  At rest it
is minus the tool's weight; it includes the tool's inertia in motion.

Output: what a real sensor reports, the load the tool side applies to it, i.e. the NEGATED
simulator wrench.  At rest it reads the tool's weight (pointing down); after :meth:`tare`,
an external force F pushed on the tool reads +F.

Per sample, in this order: ``-raw + bias + drift * t + noise``, clipped to the range (the
transducer saturates on its total load, tool weight and bias included), rounded to the
resolution (the converter's whole counts; the tare offset is whole counts too), then the
tare offset is subtracted.  Order of the six axes: [Fx, Fy, Fz, Tx, Ty, Tz] (N, N m).

Numbers: force range +-65 N (§6.2.2, "meant to be used to measure medium forces, up to
65 N"); torque range +-5 N m is an estimate (the thesis gives none; 65 N with 5 N m is the
pairing of commercial six-axis sensors of that class).  Noise, bias, drift and resolution
default to zero (ideal): the thesis only says the sensor "is not sensitive to small forces".
The teleoperation loop gives it noise, a bias and :data:`FORCE_RESOLUTION` /
:data:`TORQUE_RESOLUTION` (``twin.teleop.loop.LoopConfig``).

The arithmetic runs in the kernels ``ft_read``, ``ft_tare_start``, ``ft_tare_add`` and
``ft_clear_tare`` of ``twin.hardware._kernels`` on ``ForceTorqueSensor.kernel_params`` (rows
range, noise std, bias, drift, resolution) and ``ForceTorqueSensor.kernel_state`` (tare
offset, window sum, samples left, window length).  The noise is an input of ``ft_read``:
:meth:`read` draws ``rng.standard_normal(6)`` for it on every call of a noisy sensor (and
nothing otherwise).
"""

from __future__ import annotations

import math

import numpy as np

from twin._types import ArrayLike, BoolArray, FloatArray

from . import _kernels as _k
from . import _validate as _v
from ._record import Record

#: Force range (N), every force axis: §6.2.2.
FORCE_RANGE = 65.0

#: Torque range (N m), every torque axis: an estimate (see the module docstring).
TORQUE_RANGE = 5.0

#: Resolution of the slave sensor's force readings (N): an estimate.  The thesis does not say
#: how the sensor is read: through the MultiQ-3's 12-bit A/D (§4.2.4) a +-65 N span would
#: step by 32 mN, which is coarser than the 0.05 N noise the loop gives it; we assume a
#: sensor with a converter of its own, about 2 mN a count (a 16-bit span over +-65 N is
#: 1.98 mN), and take the power of two just below, 2^-9 N = 1.95 mN (66,560 counts over the
#: span, a 17-bit range): readings are then exact binary fractions, which the log stores in
#: a few bits (docs/logging.md, Cost).  The range is a whole number of counts (33,280).
FORCE_RESOLUTION = 2.0 ** -9

#: Resolution of the torque readings (N m): an estimate, as :data:`FORCE_RESOLUTION`: about
#: 0.15 mN m a count (16 bits over +-5 N m), as the power of two below, 2^-13 N m =
#: 0.122 mN m (40,960 counts to the range).
TORQUE_RESOLUTION = 2.0 ** -13

#: Default length of a tare window: 100 samples = 0.1 s at the 1 kHz control rate (§7.1),
#: which averages the noise on the stored offset down by 10x.
TARE_SAMPLES = 100

# the noise of an ideal sensor (never written: ft_read only reads it)
_NO_NOISE = np.zeros(6)


class FTReading(Record):
    """One sample of the sensor; unpacks like a tuple as ``wrench, saturated``.

    Attributes:
        wrench: [Fx, Fy, Fz, Tx, Ty, Tz] (N, N m) in the sensor frame, tared.
        saturated: whether each axis was clipped at its range on this sample.
    """

    __slots__ = ()
    _fields = (("wrench", np.float64), ("saturated", np.bool_))

    @property
    def wrench(self) -> FloatArray:
        """[Fx, Fy, Fz, Tx, Ty, Tz] (N, N m), tared."""
        return self._data[0]

    @property
    def saturated(self) -> BoolArray:
        """Whether each axis was clipped at its range."""
        return self._data[1]


class ForceTorqueSensor:
    """A six-axis force/torque sensor sampled once per control tick.

    Args:
        force_range: clip level (N), scalar or one per force axis.
        torque_range: clip level (N m), scalar or one per torque axis.
        noise_std: standard deviation of the white Gaussian noise (N, N m), scalar or (6,).
        bias: constant offset (N, N m), scalar or (6,).
        drift: slow linear drift of the offset (N/s, N m/s), scalar or (6,); the offset at
            time t is ``bias + drift * t``.
        rng: a ``numpy.random.Generator``, required when any ``noise_std`` > 0; the same
            seed and the same inputs give the same readings.
        force_resolution: step of the force readings (N), scalar or one per force axis;
            readings and the tare offset are whole multiples of it (0: continuous).
        torque_resolution: step of the torque readings (N m), likewise.

    Attributes:
        range: clip level of each of the six axes.
        resolution: step of each of the six axes (0: continuous).
        kernel_params: the kernels' constants, float64 (5, 6), read-only (``_kernels``).
        kernel_state: the kernels' state, float64 (14,): tare offset, window sum, samples
            left, window length.
    """

    def __init__(self, *, force_range: ArrayLike = FORCE_RANGE,
                 torque_range: ArrayLike = TORQUE_RANGE, noise_std: ArrayLike = 0.0,
                 bias: ArrayLike = 0.0, drift: ArrayLike = 0.0,
                 rng: np.random.Generator | None = None, force_resolution: ArrayLike = 0.0,
                 torque_resolution: ArrayLike = 0.0) -> None:
        fr = _v.spec("force_range", force_range, 3, positive=True)
        tr = _v.spec("torque_range", torque_range, 3, positive=True)
        self.range = _v.frozen(np.concatenate([fr, tr]))
        fq = _v.spec("force_resolution", force_resolution, 3, nonnegative=True)
        tq = _v.spec("torque_resolution", torque_resolution, 3, nonnegative=True)
        self.resolution = _v.frozen(np.concatenate([fq, tq]))
        if (self.resolution > self.range).any():  # a reading would round beyond the range
            j = int(np.argmax(self.resolution > self.range))
            name = "force_resolution" if j < 3 else "torque_resolution"
            raise ValueError(f"{name}: {self.resolution[j]:g} is coarser than the range "
                             f"{self.range[j]:g} of axis {j}")
        self.noise_std = _v.spec("noise_std", noise_std, 6, nonnegative=True)
        self.bias = _v.spec("bias", bias, 6)
        self.drift = _v.spec("drift", drift, 6)
        self._noisy = bool((self.noise_std > 0).any())
        if rng is not None and not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng: expected a numpy.random.Generator, got {type(rng).__name__}")
        if self._noisy and rng is None:
            raise ValueError("rng: a numpy.random.Generator is required when noise_std > 0")
        self.rng = rng
        #: Constants of the kernels, float64 (5, 6), read-only: rows ``_kernels.FT_RANGE``
        #: (N, N m), ``FT_STD``, ``FT_BIAS``, ``FT_DRIFT`` (per s) and ``FT_RES``.
        self.kernel_params = _v.frozen([self.range, self.noise_std, self.bias, self.drift,
                                        self.resolution])
        #: State of the kernels, float64 (14,): [0:6] tare offset, [6:12] the open window's
        #: sum, [12] samples left in it (0: none), [13] its length.  Mutated in place.
        self.kernel_state = np.zeros(_k.FT_STATE_SIZE)

    @classmethod
    def slave(cls, *, noise_std: ArrayLike = 0.0, bias: ArrayLike = 0.0, drift: ArrayLike = 0.0,
              rng: np.random.Generator | None = None, force_resolution: ArrayLike = 0.0,
              torque_resolution: ArrayLike = 0.0) -> ForceTorqueSensor:
        """The slave's wrist sensor: +-65 N (§6.2.2), +-5 N m (estimate)."""
        return cls(noise_std=noise_std, bias=bias, drift=drift, rng=rng,
                   force_resolution=force_resolution, torque_resolution=torque_resolution)

    def __repr__(self) -> str:
        return (f"ForceTorqueSensor(range={self.range.tolist()}, "
                f"noise_std={self.noise_std.tolist()}, resolution={self.resolution.tolist()})")

    @property
    def noisy(self) -> bool:
        """Whether any ``noise_std`` > 0: then every :meth:`read` draws
        ``rng.standard_normal(6)``, and a caller of the ``ft_read`` kernel must too."""
        return self._noisy

    @property
    def offset(self) -> FloatArray:
        """The tare offset subtracted from every reading (N, N m)."""
        return _v.frozen(self.kernel_state[_k.FT_OFFSET:_k.FT_OFFSET + 6])

    @property
    def taring(self) -> bool:
        """Whether a tare window started by ``tare(n)`` is still collecting samples."""
        return self.kernel_state[_k.FT_LEFT] > 0.0

    def read(self, raw_wrench: ArrayLike, t: float) -> FTReading:
        """One sample: the sensor's reading of the simulator's wrench at time ``t``.

        Args:
            raw_wrench: [force; torque] the arm exerts on the tool subtree, in the sensor
                site frame (N, N m), shape ``(6,)``: MuJoCo's force and torque sensors.
            t: simulation time (s), for the drift.

        Returns:
            The tared :class:`FTReading`.  While a tare window is open its samples are
            returned with the previous offset; the new one applies from the next call on.

        Raises:
            ValueError: wrong shape or non-finite ``raw_wrench``, non-finite ``t``.
        """
        if not (type(raw_wrench) is np.ndarray and raw_wrench.dtype is _v.F64
                and raw_wrench.shape == (6,)):
            raw_wrench = _v.one("raw_wrench", raw_wrench, 6)
        if not (type(t) is float and math.isfinite(t)):
            if not np.isfinite(raw_wrench).all():  # the wrench's error comes first
                _v.raise_for("raw_wrench", _k.ERR_NONFINITE)
            t = _v.finite_scalar("t", t)
        noise = self.rng.standard_normal(6) if self._noisy else _NO_NOISE
        wrench, sat = np.empty(6), np.empty(6, dtype=np.bool_)
        status = _k.ft_read(self.kernel_params, self.kernel_state, raw_wrench, t, noise,
                            wrench, sat)
        if status < 0:
            _v.raise_for("raw_wrench", status)
        return FTReading(wrench, sat)

    def tare(self, n: int = TARE_SAMPLES, *, samples: ArrayLike | None = None) -> None:
        """Zero the sensor on its current mean reading.

        Without ``samples``: average the next ``n`` readings (before any tare) and subtract
        that mean from every reading after them.  With ``samples``: readings as returned by
        :meth:`read` under the current offset, shape ``(6,)`` or ``(N, 6)``; their mean is
        added to the offset at once (so they would read zero on average).  Either cancels a
        tare window still open.

        Raises:
            ValueError: ``n`` not a positive integer, or bad ``samples``.
        """
        if samples is not None:
            s = np.reshape(_v.samples("samples", samples, 6), (-1, 6))
            if not s.shape[0]:
                raise ValueError("samples: expected at least one reading, got none")
            _k.ft_tare_add(self.kernel_params, self.kernel_state, s.mean(axis=0))
            return
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
            raise ValueError(f"n: expected a positive number of samples, got {n!r}")
        _k.ft_tare_start(self.kernel_state, float(n))  # state is float64

    def clear_tare(self) -> None:
        """Forget the tare offset (and any open tare window)."""
        _k.ft_clear_tare(self.kernel_state)
