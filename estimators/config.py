"""Validated configuration of the Kalman filters, shared by every estimator.

All checks happen in the constructors: a wrong shape or an impossible value raises
:class:`~estimators.errors.EstimatorConfigError` naming the argument, instead of
failing later inside numpy.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .errors import EstimatorConfigError
from .opening import WalkOpening
from .provenance import Constant, Constants
from .two_mass_model import DISCRETISATIONS, INV_T2, N_STATES, PSI, TwoMassModel

if TYPE_CHECKING:  # load_steps imports this module's helpers, so only the annotation names it here
    from .load_steps import LoadSteps


def positive(name: str, value, *, allow_zero: bool = False) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise EstimatorConfigError(name, "a number", value) from None
    if not np.isfinite(number) or number < 0 or (number == 0 and not allow_zero):
        raise EstimatorConfigError(name, "a finite number >= 0" if allow_zero else "a finite number > 0", value)
    return number


def covariance(name: str, value, *, definite: bool, states: int = N_STATES) -> np.ndarray:
    """A ``states x states`` symmetric positive (semi)definite matrix, or ``states``
    variances for a diagonal one."""
    kind = "positive definite" if definite else "positive semidefinite"
    expected = (f"a symmetric {kind} {states}x{states} matrix or {states} "
                f"{'positive' if definite else 'non-negative'} variances")
    if states > N_STATES:
        expected += " (identify: Tc adds the shaft's resonance psi to the state, T1 its 1/T1 at the end)"
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise EstimatorConfigError(name, expected, value) from None
    if array.shape == (states,):
        array = np.diag(array)
    if array.shape != (states, states) or not np.all(np.isfinite(array)):
        raise EstimatorConfigError(name, expected, value)
    if not np.array_equal(array, array.T):
        if not np.allclose(array, array.T, rtol=1e-12, atol=0):
            raise EstimatorConfigError(name, expected + " (it is not symmetric)", value)
        array = 0.5 * (array + array.T)
    eigenvalues = np.linalg.eigvalsh(array)
    scale = max(float(np.abs(eigenvalues).max()), 1e-300)
    if definite and eigenvalues.min() <= 0:
        raise EstimatorConfigError(name, expected, value)
    if not definite and eigenvalues.min() < -1e-12 * scale:
        raise EstimatorConfigError(name, expected, value)
    return array


def state_vector(name: str, value, states: int = N_STATES) -> np.ndarray:
    names = "[w1, w2, ms, mL, 1/T2" + (", ...]" if states > N_STATES else "]")
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise EstimatorConfigError(name, f"{states} numbers {names}", value) from None
    if array.shape != (states,) or not np.all(np.isfinite(array)) or np.any(array[4:] <= 0):
        rest = " and the rest" * (states > N_STATES)
        raise EstimatorConfigError(name, f"{states} finite numbers {names} with 1/T2{rest} > 0",
                                   value)
    return array


CONSTANTS = Constants(
    Constant("Q.w1", 1e-8, "pu^2 per sample", "derived", "from the model: the speed equations are exact given me; "
             "it absorbs rounding and discretisation"),
    Constant("Q.w2", 1e-8, "pu^2 per sample", "derived", "as Q.w1, from the model"),
    Constant("Q.ms", 1e-4, "pu^2 per sample", "tuned", "on tests/synthetic.py's drives (8 s prototype runs): the "
             "shaft's stiffness and damping the model leaves out"),
    Constant("Q.mL", 1e-3, "pu^2 per sample", "tuned", "on tests/synthetic.py's drives: a load step followed within "
             "about 0.1 s (0.45 pu per sqrt(s))"),
    Constant("Q.inv_T2", 1e-7, "1/s^2 per sample", "checked", "chosen on the band calibration study "
             "(tests/findings/band_calibration.py), checked on the identification, joint and change tables not used "
             "to choose it (docs)"),
    Constant("Q.ms_joint", 1e-5, "pu^2 per sample", "checked", "chosen on identification.py --joint-search, "
             "checked on --joint-seeds and --joint-gentle (docs)"),
    Constant("Q.psi", 1e-2, "rad^4/s^4 per sample", "tuned", "on tests/synthetic.py's drives: keeps psi open "
             "without letting it drift"),
    Constant("Q.inv_T1", 1e-7, "1/s^2 per sample", "derived", "as Q.inv_T2: a motor's inertia does not change, "
             "the walk only keeps 1/T1 open"),
    Constant("P0.w1", 1.0, "pu^2", "derived", "from a drive at rest: 1 pu of doubt"),
    Constant("P0.w2", 1.0, "pu^2", "derived", "as P0.w1, from a drive at rest"),
    Constant("P0.ms", 1.0, "pu^2", "derived", "as P0.w1, from a drive at rest"),
    Constant("P0.mL", 0.01, "pu^2", "tuned", "on the gentle profiles of tests/findings/identification.py: a run "
             "starts at rest and unloaded; a load free to be anything takes the place of 1/T2 in the first "
             "acceleration"),
    Constant("P0.inv_T2", 25.0, "1/s^2", "derived", "from the range: from any start in [0.5, 6.5] T2N the truth is "
             "within about two standard deviations (5 1/s)"),
    Constant("P0.psi", 2e6, "rad^4/s^4", "derived", "from the range: a shaft 0.6-1.6x the assumed within about two "
             "standard deviations (1400 rad^2/s^2)"),
    Constant("P0.inv_T1", 0.0625, "(1/T1)^2 relative", "derived", "from the range: a T1 0.7-2x the assumed "
             "within about two standard deviations of 1/T1 (0.25/T1)"),
    Constant("R", 1e-6, "pu^2", "derived", "from a speed noise of 0.001 pu; give the variance of your measurement "
             "(measurement_noise_variance reads it off the data)"),
)
# The defaults for identification, with their provenance in CONSTANTS.
DEFAULT_Q = tuple(CONSTANTS.value(f"Q.{s}") for s in ("w1", "w2", "ms", "mL", "inv_T2"))
DEFAULT_P0 = tuple(CONSTANTS.value(f"P0.{s}") for s in ("w1", "w2", "ms", "mL", "inv_T2"))
DEFAULT_R = CONSTANTS.value("R")
# with the shaft identified (identify: [T2, Tc]): the state gains psi, the squared resonance
DEFAULT_Q_JOINT = tuple(CONSTANTS.value(f"Q.{s}") for s in ("w1", "w2", "ms_joint", "mL", "inv_T2", "psi"))
DEFAULT_P0_JOINT = DEFAULT_P0 + (CONSTANTS.value("P0.psi"),)
# what may be identified, in this order: T2 always, with the motor's T1 and the shaft's Tc
IDENTIFIABLE = (("T2",), ("T2", "Tc"), ("T1", "T2"), ("T1", "T2", "Tc"))
PARAMETERS = ("T1", "T2", "Tc")
# the longest measurement delay (samples) the filters pair with an older torque: 5 s at 5 ms,
# far beyond a logger's or a fieldbus's few samples (each sample of it is a real of state)
MAX_DELAY = 1000
# the slowest current loop the filters model (s): a torque bandwidth of 1.6 Hz is no current loop
# but a mechanical effect the model would have to carry
MAX_TORQUE_LAG = 0.1
# how the measured speed relates to the motor's: its value at the sample, or its mean over the
# sample before (an encoder's count difference)
SPEEDS = ("sampled", "averaged")


@dataclass(frozen=True, eq=False)
class FilterConfig:
    """Everything an NEKF needs except its initial state.

    Parameters
    ----------
    T1
        known motor time constant (s).
    Tc
        known shaft time constant (s); with ``identify=("T2", "Tc")`` where psi starts.
    Ts
        the sampling time (s).
    Q
        process-noise covariance (5x5 or its diagonal; 6 with the shaft identified); None:
        the defaults in the notes.
    R
        measurement-noise variance of ``w1`` (pu^2).
    P0
        initial covariance (5x5 or its diagonal; 6 with the shaft identified); None: the
        defaults in the notes.
    discretisation
        ``"zoh"`` (exact zero-order hold, default: no discretisation error when the torque
        is held over each sample, as a digital drive holds it), ``"euler"`` (the paper's
        Eq. 9: against an accurately integrated plant a bias of tens of percent in T2 at
        Ts = 5 ms, tests/test_convergence.py) or ``"substeps"``; see
        :mod:`estimators.two_mass_model`.
    substeps
        Euler sub-steps per Ts with ``discretisation="substeps"``.
    inv_T2_bounds
        the physical interval ``[lo, hi]`` (1/s) of ``1/T2``. After every update and
        every prediction the estimate of ``1/T2`` is clipped into it (estimate
        projection; the covariance is left as it is), so that a transient of the filter
        cannot produce a negative or absurd inertia. Default: T2 between 0.02 s and 20 s.
    identify
        ``("T2",)`` (default: T1 and Tc known), or T2 with the shaft's ``"Tc"``, the motor's
        ``"T1"`` or both, in any order (kept as ``("T1", "T2", "Tc")`` orders them): each is
        identified as well, starting from ``Tc`` and ``T1`` (needs ``discretisation="zoh"``).
    load_steps
        the load torque's model: ``"default"`` (a :class:`~estimators.load_steps.LoadSteps`
        with the shaft or T1 identified, None with T2 alone: a load free to walk takes up the
        torque an inertia being identified explains), None (the random walk of ``Q``
        throughout) or a :class:`~estimators.load_steps.LoadSteps`: nearly constant between
        steps found in the innovations (:mod:`estimators.load_steps`).
    Tc_bounds
        ``[lo, hi]`` (s) of the shaft's time constant with ``identify=("T2", "Tc")``: psi
        is clipped into ``[(1/T1 + 1/T2_max)/hi, (1/T1 + 1/T2_min)/lo]``, the resonances
        those bounds allow with any T2 inside its own. Default 0.1 ms to 0.1 s.
    T1_bounds
        ``[lo, hi]`` (s) of the motor's time constant where it is identified: 1/T1 is clipped
        into ``[1/hi, 1/lo]``. Default None: half to twice the assumed ``T1``, which a motor's
        datasheet and the coupling's inertia rarely miss by more; wider bounds let a filter
        on data that cannot tell T1 from the shaft run to a soft shaft and a heavy motor.
    delay
        whole samples ``d`` by which the measurement lags the torque: ``y(k) = w1(k - d)``
        (a logger or fieldbus that delivers an older speed, a speed computed a sample
        late). The filters then pair ``y(k)`` with ``me(k - d)``, which makes Eq. 4
        exact again: at sample ``k`` they estimate the drive's state at ``k - d`` (for
        the first ``d`` samples the first torque, as a logger's buffer starts full),
        and the resets of ``resets`` take effect ``d`` samples later. Default 0
        (:mod:`estimators.inputs`).
    torque_lag
        the time constant ``Tq`` (s) of the current loop between the torque command the
        filters are given and the motor's torque, ``Tq dm/dt = me - m``: the filters take
        the lagged torque's mean over each sample (:mod:`estimators.inputs`). Default 0:
        the torque is the command.
    speed
        ``"sampled"`` (default): ``y(k)`` is the motor speed at ``t_k``; ``"averaged"``: its mean
        over the sample before, ``[t_k-1, t_k]``, as an incremental encoder's count difference
        over the sample measures it. The filters then take the mean of the torques of two
        samples (:mod:`estimators.inputs`).
    opening
        the random walk of 1/T2 while a member is young: ``"default"`` (a
        :class:`~estimators.opening.WalkOpening` with the shaft or T1 identified, None with T2
        alone), None (the walk of ``Q`` throughout) or a
        :class:`~estimators.opening.WalkOpening`: widened for its first ``seconds`` of data,
        then narrowed back to ``Q``'s over as long again (:mod:`estimators.opening`).

    Notes
    -----
    The defaults are for identification on an ordinary drive, not for a paper comparison
    (each value with its provenance in :data:`CONSTANTS`; the documentation's "Identifying
    your drive" has the tables they were chosen and checked on):

    - ``R = 1e-6``, a speed noise of 0.001 pu; give the variance of your measurement
      (:func:`~estimators.measurement_noise_variance` reads it off the data);
    - ``Q = diag(1e-8, 1e-8, 1e-4, 1e-3, 1e-7)``: the speed equations are exact given
      ``me``, the shaft torque carries the stiffness and damping the model leaves out, the
      load torque is a random walk of 0.45 pu per sqrt(s) (a load step followed within
      about 0.1 s), and 1/T2 a slow drift of 0.0045 (1/s) per sqrt(s): a change of the load
      is called by the change detection (:mod:`estimators.changes`), which corrects the
      members, or, too small to be called, re-opens the covariance of 1/T2;
    - ``P0 = diag(1, 1, 1, 0.01, 25)``: 1 pu of doubt on the speeds and the shaft torque;
      0.1 pu on the load torque, for a run that starts at rest and unloaded (the first
      acceleration carries only the product (ms - mL)/T2, and a load torque free to be
      anything takes the place of 1/T2); a standard deviation of 5 1/s on 1/T2, so that
      from any start in [0.5, 6.5] T2N the truth is within about two standard deviations.

    With ``identify=("T2", "Tc")`` the state has a sixth entry ``psi`` (the squared
    shaft resonance, :mod:`estimators.two_mass_model`) and the defaults are
    ``Q = diag(1e-8, 1e-8, 1e-5, 1e-3, 1e-7, 1e-2)``, ``P0 = diag(1, 1, 1, 0.01, 25,
    2e6)``: the shaft torque's process noise is smaller, since the stiffness is now part
    of what is estimated (with more, the filter explains the shaft's oscillation by noise
    instead); psi starts from the assumed Tc with a standard deviation of 1400
    rad^2/s^2, about half its value for T2 = 2 T2N, so that a shaft 0.6-1.6x the assumed
    one is within about two standard deviations, and its random walk keeps it open
    without letting it drift.

    With T1 identified the state ends with ``1/T1`` (:mod:`estimators.two_mass_model`),
    starting from the assumed ``T1`` with a standard deviation of ``0.25/T1`` (a T1 0.7-2x the
    assumed within about two standard deviations) and a walk of 1e-7 (1/s)^2 a sample, as
    1/T2's: a motor's inertia does not change.
    """

    T1: float = 0.203
    Tc: float = 0.0026
    Ts: float = 0.005
    Q: np.ndarray | None = None  # None: the defaults in the notes, for what is identified
    R: float = DEFAULT_R
    P0: np.ndarray | None = None
    discretisation: str = "zoh"
    substeps: int = 10
    inv_T2_bounds: tuple[float, float] = (0.05, 50.0)
    identify: tuple[str, ...] = ("T2",)
    Tc_bounds: tuple[float, float] = (1e-4, 0.1)
    T1_bounds: tuple[float, float] | None = None  # None: [T1/2, 2 T1]
    load_steps: LoadSteps | str | None = "default"
    delay: int = 0
    torque_lag: float = 0.0
    speed: str = "sampled"
    opening: WalkOpening | str | None = "default"

    def __post_init__(self):
        set_ = object.__setattr__
        for name in ("T1", "Tc", "Ts"):
            set_(self, name, positive(name, getattr(self, name)))
        set_(self, "identify", _identify(self.identify))
        joint, motor = self.joint, self.motor
        if (joint or motor) and self.discretisation != "zoh":
            raise EstimatorConfigError("discretisation", f"zoh with identify [{', '.join(self.identify)}] (identifying "
                                       "T1 or Tc needs the exact zero-order hold)", self.discretisation)
        states = self.states
        set_(self, "R", positive("R", self.R))
        Q, P0 = list(DEFAULT_Q_JOINT if joint else DEFAULT_Q), list(DEFAULT_P0_JOINT if joint else DEFAULT_P0)
        if motor:  # 1/T1 last, its initial doubt relative to the assumed T1
            Q.append(CONSTANTS.value("Q.inv_T1"))
            P0.append(CONSTANTS.value("P0.inv_T1") / self.T1**2)
        set_(self, "Q", covariance("Q", np.diag(Q) if self.Q is None else self.Q, definite=False, states=states))
        set_(self, "P0", covariance("P0", np.diag(P0) if self.P0 is None else self.P0, definite=True, states=states))
        if self.discretisation not in DISCRETISATIONS:
            raise EstimatorConfigError("discretisation", f"one of {', '.join(DISCRETISATIONS)}", self.discretisation)
        if isinstance(self.substeps, bool) or not isinstance(self.substeps, (int, np.integer)) or self.substeps < 1:
            raise EstimatorConfigError("substeps", "an integer >= 1", self.substeps)
        try:
            lo, hi = (float(v) for v in self.inv_T2_bounds)
        except (TypeError, ValueError):
            raise EstimatorConfigError("inv_T2_bounds", "two numbers [lo, hi] with 0 < lo < hi", self.inv_T2_bounds) from None
        if not (0 < lo < hi < np.inf):
            raise EstimatorConfigError("inv_T2_bounds", "two numbers [lo, hi] with 0 < lo < hi", self.inv_T2_bounds)
        set_(self, "inv_T2_bounds", (lo, hi))
        try:
            Tc_lo, Tc_hi = (float(v) for v in self.Tc_bounds)
        except (TypeError, ValueError):
            raise EstimatorConfigError("Tc_bounds", "two times [lo, hi] (s) with 0 < lo < hi", self.Tc_bounds) from None
        if not (0 < Tc_lo < Tc_hi < np.inf):
            raise EstimatorConfigError("Tc_bounds", "two times [lo, hi] (s) with 0 < lo < hi", self.Tc_bounds)
        if joint and not Tc_lo <= self.Tc <= Tc_hi:
            raise EstimatorConfigError("Tc", f"a time inside Tc_bounds [{Tc_lo:g}, {Tc_hi:g}] s", self.Tc)
        set_(self, "Tc_bounds", (Tc_lo, Tc_hi))
        if self.T1_bounds is None:
            set_(self, "T1_bounds", (0.5 * self.T1, 2.0 * self.T1))
        try:
            T1_lo, T1_hi = (float(v) for v in self.T1_bounds)
        except (TypeError, ValueError):
            raise EstimatorConfigError("T1_bounds", "two times [lo, hi] (s) with 0 < lo < hi", self.T1_bounds) from None
        if not (0 < T1_lo < T1_hi < np.inf):
            raise EstimatorConfigError("T1_bounds", "two times [lo, hi] (s) with 0 < lo < hi", self.T1_bounds)
        if motor and not T1_lo <= self.T1 <= T1_hi:
            raise EstimatorConfigError("T1", f"a time inside T1_bounds [{T1_lo:g}, {T1_hi:g}] s", self.T1)
        set_(self, "T1_bounds", (T1_lo, T1_hi))
        if (isinstance(self.delay, bool) or not isinstance(self.delay, (int, np.integer))
                or not 0 <= self.delay <= MAX_DELAY):
            raise EstimatorConfigError("delay", f"a whole number of samples in 0 ... {MAX_DELAY}", self.delay)
        set_(self, "delay", int(self.delay))
        if self.speed not in SPEEDS:
            raise EstimatorConfigError("speed", f"one of {', '.join(SPEEDS)}", self.speed)
        set_(self, "torque_lag", positive("torque_lag", self.torque_lag, allow_zero=True))
        if self.torque_lag > MAX_TORQUE_LAG:
            raise EstimatorConfigError("torque_lag", f"a time constant in 0 ... {MAX_TORQUE_LAG:g} s (a current loop's)",
                                       self.torque_lag)
        set_(self, "Q", _readonly(self.Q))
        set_(self, "P0", _readonly(self.P0))
        from .load_steps import LoadSteps  # it validates with this module's helpers

        if isinstance(self.opening, str) and self.opening == "default":
            set_(self, "opening", WalkOpening() if joint or motor else None)
        elif self.opening is not None and not isinstance(self.opening, WalkOpening):
            raise EstimatorConfigError("opening", "'default', None or a WalkOpening", self.opening)
        if isinstance(self.load_steps, str) and self.load_steps == "default":
            set_(self, "load_steps", LoadSteps() if joint or motor else None)
        elif self.load_steps is not None and not isinstance(self.load_steps, LoadSteps):
            raise EstimatorConfigError("load_steps", "'default', None or a LoadSteps", self.load_steps)
        # made once: the estimators ask for it at every sample
        set_(self, "_model", TwoMassModel(self.T1, self.Tc, self.Ts, self.discretisation, int(self.substeps), joint,
                                          motor))

    @property
    def adjusts_torque(self) -> bool:
        """Whether the filters take another torque than the logged one (a delay, a current loop
        or an averaged speed, :mod:`estimators.inputs`)."""
        return bool(self.delay or self.torque_lag or self.speed == "averaged")

    @property
    def joint(self) -> bool:
        """Whether the shaft (Tc) is identified with T2."""
        return "Tc" in self.identify

    @property
    def motor(self) -> bool:
        """Whether the motor's T1 is identified with T2."""
        return "T1" in self.identify

    @property
    def states(self) -> int:
        """The length of the filters' state: 5, one more with the shaft identified (psi), one
        more with T1 (1/T1, last)."""
        return N_STATES + int(self.joint) + int(self.motor)

    @property
    def inv_T1_bounds(self) -> tuple[float, float]:
        """The interval 1/T1 is clipped into (1/s) where T1 is identified, from ``T1_bounds``."""
        return 1.0 / self.T1_bounds[1], 1.0 / self.T1_bounds[0]

    @property
    def psi_bounds(self) -> tuple[float, float]:
        """The interval psi is clipped into (rad^2/s^2), from ``Tc_bounds`` and ``inv_T2_bounds``
        (and ``T1_bounds`` where T1 is identified)."""
        lo, hi = self.inv_T2_bounds
        eta_lo, eta_hi = self.inv_T1_bounds if self.motor else (1.0 / self.T1, 1.0 / self.T1)
        Tc_lo, Tc_hi = self.Tc_bounds
        return (eta_lo + lo) / Tc_hi, (eta_hi + hi) / Tc_lo

    def clip(self, x: np.ndarray) -> np.ndarray:
        """``x`` ``(..., s)`` with 1/T2 (and psi, 1/T1) clipped into their bounds (in place; returned)."""
        lo, hi = self.inv_T2_bounds
        x[..., INV_T2] = np.minimum(np.maximum(x[..., INV_T2], lo), hi)
        if self.joint:
            lo, hi = self.psi_bounds
            x[..., PSI] = np.minimum(np.maximum(x[..., PSI], lo), hi)
        if self.motor:
            lo, hi = self.inv_T1_bounds
            x[..., -1] = np.minimum(np.maximum(x[..., -1], lo), hi)
        return x

    @property
    def model(self) -> TwoMassModel:
        """The filters' model of the drive (:class:`~estimators.two_mass_model.TwoMassModel`)."""
        return self._model


def initial_states(config: FilterConfig, initial_T2, initial_Tc=None) -> np.ndarray:
    """Initial states ``[0, 0, 0, 0, 1/T2_i]`` of a bank, one row per initial T2 (s); with the
    shaft identified ``[0, 0, 0, 0, 1/T2_i, psi_i]``, ``psi_i = (1/T1 + 1/T2_i)/Tc_i`` from
    ``initial_Tc`` (one per member, or None: the configuration's ``Tc`` for every member)."""
    try:
        values = np.array(initial_T2, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise EstimatorConfigError("initial_T2", "a list of load time constants in seconds", initial_T2) from None
    if values.size < 1 or not np.all(np.isfinite(values)) or np.any(values <= 0):
        raise EstimatorConfigError("initial_T2", "at least one finite load time constant > 0 (s)", initial_T2)
    lo, hi = config.inv_T2_bounds
    if np.any(values > 1 / lo) or np.any(values < 1 / hi):  # 1/T2 outside [lo, hi], without overflow
        raise EstimatorConfigError(
            "initial_T2", f"values inside the bounds [{1 / hi:g}, {1 / lo:g}] s set by inv_T2_bounds", initial_T2
        )
    states = np.zeros((values.size, config.states))
    states[:, INV_T2] = 1.0 / values
    if initial_Tc is not None and not config.joint:
        raise EstimatorConfigError("initial_Tc", "no initial Tc unless identify has Tc", initial_Tc)
    if config.motor:
        states[:, -1] = 1.0 / config.T1
    if config.joint:
        states[:, PSI] = (1.0 / config.T1 + states[:, INV_T2]) / _initial_Tc(config, initial_Tc, values.size)
    return states


def _identify(value) -> tuple[str, ...]:
    """``identify`` in the order of :data:`PARAMETERS`: T2, with any of T1 and Tc."""
    expected = "T2 with any of T1 and Tc, each once: [T2], [T2, Tc], [T1, T2] or [T1, T2, Tc]"
    try:
        names = list(value)
    except TypeError:
        raise EstimatorConfigError("identify", expected, value) from None
    if isinstance(value, str) or not all(isinstance(n, str) and n in PARAMETERS for n in names) \
            or len(set(names)) != len(names):
        raise EstimatorConfigError("identify", expected, value)
    ordered = tuple(n for n in PARAMETERS if n in names)
    if ordered not in IDENTIFIABLE:
        raise EstimatorConfigError("identify", expected, value)
    return ordered


def _initial_Tc(config: FilterConfig, initial_Tc, members: int) -> np.ndarray:
    if initial_Tc is None:
        return np.full(members, config.Tc)
    expected = f"{members} shaft time constants (s), one per member, inside Tc_bounds {list(config.Tc_bounds)}"
    try:
        values = np.array(initial_Tc, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise EstimatorConfigError("initial_Tc", expected, initial_Tc) from None
    lo, hi = config.Tc_bounds
    if values.size != members or not np.all((values >= lo) & (values <= hi)):
        raise EstimatorConfigError("initial_Tc", expected, initial_Tc)
    return values


def _readonly(array: np.ndarray) -> np.ndarray:
    array = np.array(array, dtype=float)
    array.setflags(write=False)
    return array
