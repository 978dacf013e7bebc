"""The custom current amplifiers (§4.2.3, Appendix B) behind the MultiQ-3's D/A outputs.

Each motor has an LMD18200 H-bridge board (the thesis writes "LM18200") driven by one
analog output of the MultiQ-3 (§4.2.4) for the current magnitude and a digital DIR line for
the direction ("the direction of each motor is controlled using a separate control signal",
§6.2).  Appendix B gives the command voltage for a desired current, fitted to the linearity
checks of Figures B.3-B.5:

* 90 W (RE 35, shoulders A2, A3, A5, A6): ``V = 1.96 + (I - 0.1) * 5.4``   (B.1)
* 80 W (F 2260, waists A1, A4):          ``V = 2.55 + (I - 0.1) * 1.1``   (B.2)
* 1.5 W (RE 10, roll A7):                ``V = 30 * I``                   (B.3)

with I the current magnitude (A).  (B.1) and (B.2) start at 0.1 A ("the step") with 1.96 V
and 2.55 V ("the starting voltage"); their lines cross zero current at 1.42 V and 2.44 V.

Model (docs/hardware.md):

* drive: a static current source ``|I| = max(0, i_start + (V - v_start) / slope)``, the
  fit inverted and extended linearly down to zero current; no current below that voltage.
* command policy ``low_current``: ``"extrapolate"`` (default) applies (B.1)-(B.3) to every
  ``|I|``, as written (V = 1.42 V for I = 0 on a shoulder), so that the drive delivers the
  desired current at every magnitude below saturation; ``"deadband"`` commands 0 V below
  ``i_start`` (0.1 A), so that torques under 14.4 mN m (shoulders) and 25 mN m (waists)
  are not rendered.
* D/A: ``dac_bits`` = 13 (§4.2.4) over ``dac_range`` = +-5 V (not in the thesis: the range
  of the MultiQ-3 analog outputs in the Linux comedi driver ``multiq3.c``), rounding to the
  nearest code and saturating at the top code, 4095 * 10 / 8192 = 4.9988 V.  That caps the
  reachable currents at 0.663 A (shoulders; peak 2.74 A needs 16.2 V by (B.1)), 2.326 A
  (waists) and 0.167 A (roll): ``DriveBank.max_current``.
* current limit: ``master()`` also caps each drive at its motor's peak (stall) current of
  §4.2.3, which only matters if a wider D/A range is assumed.

The arithmetic runs in the kernels ``drive_command``, ``drive_ideal_voltage`` and
``drive_current_for_voltage`` of ``twin.hardware._kernels`` on ``DriveBank.kernel_params``
(float64 (11, n), one column per drive; the rows are listed there).  Drives have no state.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from twin._types import ArrayLike, BoolArray, FloatArray, IntArray

from . import _kernels as _k
from . import _validate as _v
from ._record import Record
from .encoders import MOTOR_NAMES
from .motors import MASTER_PEAK_CURRENT

#: D/A resolution of the MultiQ-3 (§4.2.4: "8 analog outputs which receive signals from
#: 13-bit D/A converters").  The Linux comedi driver declares 12 bits (maxdata 0x0fff).
DAC_BITS = 13

#: D/A output range (V).  Not in the thesis: +-5 V is the MultiQ-3 analog-output range in
#: the Linux comedi driver ``multiq3.c`` (``range_bipolar5``).  An assumption.
DAC_RANGE = (-5.0, 5.0)

#: (starting voltage V, starting current A, slope V/A) of (B.1), (B.2), (B.3).
FIT_90W = (1.96, 0.1, 5.4)
FIT_80W = (2.55, 0.1, 1.1)
FIT_1W5 = (0.0, 0.0, 30.0)
_MASTER_FITS = (FIT_80W, FIT_90W, FIT_90W, FIT_80W, FIT_90W, FIT_90W, FIT_1W5)

#: Which equation of Appendix B drives each motor, A-order.
MASTER_EQUATIONS = ("B.2", "B.1", "B.1", "B.2", "B.1", "B.1", "B.3")

LOW_CURRENT_POLICIES = ("extrapolate", "deadband")


class DriveCommand(Record):
    """What one call of :meth:`DriveBank.command` sends and what the drives deliver.

    Unpacks like a tuple in this order: ``voltage, code, direction, current, saturated``.

    Attributes:
        voltage: D/A output of each channel (V, quantised and saturated, >= 0).
        code: the D/A code of each channel (``voltage = code * lsb``).
        direction: the DIR line of each channel, +1 or -1 (+1 for a zero current).
        current: the signed current each drive delivers for that voltage and direction (A).
        saturated: whether the desired voltage was beyond the top D/A code, or the
            current the voltage asks for beyond the drive's current limit.
    """

    __slots__ = ()
    _fields = (("voltage", np.float64), ("code", np.int64), ("direction", np.int64),
               ("current", np.float64), ("saturated", np.bool_))

    @property
    def voltage(self) -> FloatArray:
        """D/A output voltage (V), quantised and saturated, >= 0."""
        return self._data[0]

    @property
    def code(self) -> IntArray:
        """D/A code (voltage = code * lsb)."""
        return self._data[1]

    @property
    def direction(self) -> IntArray:
        """DIR line, +1 or -1."""
        return self._data[2]

    @property
    def current(self) -> FloatArray:
        """Signed current the drive delivers (A)."""
        return self._data[3]

    @property
    def saturated(self) -> BoolArray:
        """Whether the D/A code or the current limit clipped the command."""
        return self._data[4]


class DriveBank:
    """Current drives behind a D/A converter (default: the master's seven, Appendix B).

    Args:
        v_start: starting voltage of each fit (V).
        i_start: starting current of each fit (A); the fit is measured from there up.
        slope: slope of each fit (V/A).
        dac_bits: D/A resolution (bits).
        dac_range: (lowest, highest) D/A output voltage (V); must bracket 0.
        low_current: ``"extrapolate"`` or ``"deadband"``, the command below ``i_start``.
        current_limit: the most current each drive can push (A), or ``None`` for no limit
            but the D/A's.  ``master()`` uses the motors' peak (stall) currents of §4.2.3:
            the supply cannot drive more through a stalled winding (inactive under the
            default +-5 V range, which caps every drive below it).
        names: a label per drive.

    Attributes:
        n: number of drives.
        lsb: D/A step (V), ``(high - low) / 2**dac_bits``.
        code_max: top D/A code; ``v_max = code_max * lsb`` is the highest output (V).
        zero_current_voltage: voltage at which each drive's current reaches zero (V).
        max_current: the largest current magnitude each drive can deliver (A): at ``v_max``
            or at ``current_limit``, whichever is lower.
        kernel_params: the kernels' constants, float64 (11, n), read-only (``_kernels``).
    """

    def __init__(self, *, v_start: ArrayLike = tuple(f[0] for f in _MASTER_FITS),
                 i_start: ArrayLike = tuple(f[1] for f in _MASTER_FITS),
                 slope: ArrayLike = tuple(f[2] for f in _MASTER_FITS), dac_bits: int = DAC_BITS,
                 dac_range: tuple[float, float] = DAC_RANGE, low_current: str = "extrapolate",
                 current_limit: ArrayLike | None = None,
                 names: Sequence[str] = MOTOR_NAMES) -> None:
        self.slope = _v.spec("slope", slope, positive=True)
        n = self.n = self.slope.size
        self.v_start = _v.spec("v_start", v_start, n, nonnegative=True)
        self.i_start = _v.spec("i_start", i_start, n, nonnegative=True)
        if (isinstance(dac_bits, bool) or not isinstance(dac_bits, int | np.integer)
                or not 1 <= dac_bits <= 24):
            raise ValueError(f"dac_bits: expected an integer in 1..24, got {dac_bits!r}")
        rng = _v.spec("dac_range", dac_range, 2)
        lo, hi = float(rng[0]), float(rng[1])
        if not lo <= 0.0 < hi:
            raise ValueError(f"dac_range: expected low <= 0 < high (V), got {(lo, hi)}")
        if low_current not in LOW_CURRENT_POLICIES:
            raise ValueError(f"low_current: {low_current!r} is not valid; "
                             f"choose one of {list(LOW_CURRENT_POLICIES)}")
        self.names = tuple(str(s) for s in names)
        if len(self.names) != n:
            raise ValueError(f"names: expected {n} labels, got {len(self.names)}")
        self.dac_bits = int(dac_bits)
        self.dac_range = (lo, hi)
        self.low_current = low_current
        self.lsb = (hi - lo) / 2**self.dac_bits
        code_min = math.floor(lo / self.lsb + 0.5)
        self.code_max = code_min + 2**self.dac_bits - 1
        self.v_max = self.code_max * self.lsb
        self.zero_current_voltage = _v.frozen(
            np.maximum(0.0, self.v_start - self.i_start * self.slope))
        if not (self.zero_current_voltage < self.v_max).all():
            raise ValueError("dac_range: the top voltage does not reach the fits' "
                             "zero-current voltages")
        self.current_limit = (None if current_limit is None else
                              _v.spec("current_limit", current_limit, n, positive=True))
        limit = np.full(n, np.inf) if current_limit is None else self.current_limit
        # the D/A code before rounding is |I| * QA + QB, the delivered |I| = code * GA + GB
        # (computed as before the kernels, so the codes are the same bit for bit)
        zero = self.v_start - self.i_start * self.slope
        p = np.empty((_k.DRV_ROWS, n))
        p[_k.DRV_I_DEAD] = self.i_start if low_current == "deadband" else 0.0
        p[_k.DRV_QA] = self.slope / self.lsb
        p[_k.DRV_QB] = [z / self.lsb + 0.5 for z in zero.tolist()]
        p[_k.DRV_GA] = self.lsb / self.slope
        p[_k.DRV_GB] = -zero / self.slope
        p[_k.DRV_LIMIT] = limit
        p[_k.DRV_CODE_MAX] = self.code_max
        p[_k.DRV_LSB] = self.lsb
        p[_k.DRV_V_START] = self.v_start
        p[_k.DRV_I_START] = self.i_start
        p[_k.DRV_SLOPE] = self.slope
        p.setflags(write=False)
        #: Constants of the kernels, float64 (11, n), read-only: rows ``_kernels.DRV_*``.
        self.kernel_params = p
        self._shape = (n,)
        self.max_current = _v.frozen(np.minimum(self.current_for_voltage(np.full(n, self.v_max)),
                                                limit))

    @classmethod
    def master(cls, *, dac_bits: int = DAC_BITS, dac_range: tuple[float, float] = DAC_RANGE,
               low_current: str = "extrapolate") -> DriveBank:
        """The prototype's drives: (B.2) waists, (B.1) shoulders, (B.3) roll, A-order;
        current limits at the peak currents of §4.2.3 (5.42, 2.74, 0.36 A)."""
        return cls(dac_bits=dac_bits, dac_range=dac_range, low_current=low_current,
                   current_limit=MASTER_PEAK_CURRENT)

    def __repr__(self) -> str:
        return (f"DriveBank(n={self.n}, dac_bits={self.dac_bits}, dac_range={self.dac_range}, "
                f"low_current={self.low_current!r})")

    # -- the fits --------------------------------------------------------------------------
    def ideal_voltage(self, current: ArrayLike) -> FloatArray:
        """Command voltage of Appendix B for ``|current|`` (V), before the D/A.

        Neither quantised nor saturated: 2.74 A on a shoulder gives 16.216 V by (B.1).
        Applies the ``low_current`` policy.

        Raises:
            ValueError: wrong shape or non-finite current.
        """
        i = _v.array("current", current, self.n)
        v = np.empty(i.shape)
        if i.ndim == 1:
            status = _k.drive_ideal_voltage(self.kernel_params, i, v)
        else:
            status = _k.drive_ideal_voltage_rows(self.kernel_params, _v.rows(i, self.n),
                                                 v.reshape(-1, self.n))
        if status < 0:
            _v.raise_for("current", status)
        return v

    def current_for_voltage(self, voltage: ArrayLike) -> FloatArray:
        """Current magnitude (A) each drive delivers for a command ``voltage`` (V).

        The inverted fit, ``max(0, i_start + (V - v_start) / slope)``.

        Raises:
            ValueError: wrong shape or non-finite voltage.
        """
        v = _v.array("voltage", voltage, self.n)
        i = np.empty(v.shape)
        if v.ndim == 1:
            status = _k.drive_current_for_voltage(self.kernel_params, v, i)
        else:
            status = _k.drive_current_for_voltage_rows(self.kernel_params, _v.rows(v, self.n),
                                                       i.reshape(-1, self.n))
        if status < 0:
            _v.raise_for("voltage", status)
        return i

    # -- one control tick ----------------------------------------------------------------
    def command(self, current: ArrayLike) -> DriveCommand:
        """D/A voltages and DIR lines for desired currents, and what the drives deliver.

        Args:
            current: desired signed motor currents (A), shape ``(n,)`` or ``(..., n)``.

        Returns:
            A :class:`DriveCommand` of arrays shaped like ``current``.

        Raises:
            ValueError: wrong shape or a non-finite current.
        """
        if not (type(current) is np.ndarray and current.dtype is _v.F64
                and current.shape == self._shape):
            current = _v.array("current", current, self.n)
        shape = current.shape
        volts, cur = np.empty(shape), np.empty(shape)
        codes, dirs = np.empty(shape, dtype=np.int64), np.empty(shape, dtype=np.int64)
        sat = np.empty(shape, dtype=np.bool_)
        if current.ndim == 1:
            status = _k.drive_command(self.kernel_params, current, volts, codes, dirs, cur, sat)
        else:
            n = self.n
            status = _k.drive_command_rows(self.kernel_params, _v.rows(current, n),
                                           volts.reshape(-1, n), codes.reshape(-1, n),
                                           dirs.reshape(-1, n), cur.reshape(-1, n),
                                           sat.reshape(-1, n))
        if status < 0:
            _v.raise_for("current", status)
        return DriveCommand(volts, codes, dirs, cur, sat)
