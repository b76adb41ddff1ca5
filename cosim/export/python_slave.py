"""The pythonfmu slave of the Python-driven estimator FMU (see :mod:`cosim.export.python_fmu`).

An FMU's own script is three lines that take the subclass of :class:`EstimatorSlave` with
its settings from :func:`~cosim.export.pythonfmu_support.cached_class`; the implementation
lives here, imported once (see :mod:`cosim.export.pythonfmu_support` for why).
"""

import numpy as np
from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Status

from .pythonfmu_support import element, entry
from pythonfmu.default_experiment import DefaultExperiment

FIELDS = ("w1", "w2", "ms", "mL", "T2")
MEMBER_FIELDS = ("w1", "w2", "ms", "mL", "T2", "weight", "score")
CODES = {0: "euler", 1: "substeps", 2: "zoh"}


class EstimatorSlave(Fmi2Slave):
    """The MNEKF of ``SETTINGS`` (a subclass's), with the variables of the native FMU."""

    SETTINGS: dict = {}
    description = "MNEKF of mnekf-cosim (Wrobel et al., Energies 2026), Python-driven"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        s, n = self.SETTINGS, len(self.SETTINGS["initial_T2"])
        self.default_experiment = DefaultExperiment(start_time=0.0, step_size=s["Ts"])
        self.n = n
        self.values = {
            "Ts": s["Ts"], "T1": s["T1"], "Tc": s["Tc"], "R": s["R"], "gamma": s["gamma"], "beta": s["beta"],
            "error_floor": s["error_floor"], "posterior": 1.0 if s["posterior"] else 0.0,
            "discretisation": float({"euler": 0, "substeps": 1, "zoh": 2}[s["discretisation"]]),
            "substeps": float(s["substeps"]), "torque_lag": s["torque_lag"], "T2_min": s["T2_bounds"][0],
            "T2_max": s["T2_bounds"][1],
        }
        self.values.update({f"Q[{i + 1}]": v for i, v in enumerate(s["Q"])})
        self.values.update({f"P0[{i + 1}]": v for i, v in enumerate(s["P0"])})
        self.values.update({f"NEKF{i + 1}.T2_initial": v for i, v in enumerate(s["initial_T2"])})
        for name in self.values:
            self.register_variable(Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                                        **entry(self.values, name)), nested=False)
        inputs = ["me", "w1"] + [f"NEKF{i + 1}.reset" for i in range(n)]
        self.values.update({name: 0.0 for name in inputs})
        for name in inputs:
            self.register_variable(Real(name, causality=Fmi2Causality.input, variability=Fmi2Variability.continuous,
                                        **entry(self.values, name)), nested=False)
        self.columns = [f"fused.{f}" for f in FIELDS] + [f"NEKF{i + 1}.{f}" for i in range(n) for f in MEMBER_FIELDS]
        self.out = np.zeros(len(self.columns))
        self._initial_outputs()
        for j, name in enumerate(self.columns):
            self.register_variable(Real(name, causality=Fmi2Causality.output, variability=Fmi2Variability.discrete,
                                        initial=Fmi2Initial.exact, getter=element(self.out, j)), nested=False)
        self.estimator = None
        self.previous_reset = np.zeros(n)
        self.time = 0.0

    def _initial_outputs(self):
        """Before the first sample: states 0, equal weights, the mean of the initial T2 (Eq. 14)."""
        T2 = [self.values[f"NEKF{i + 1}.T2_initial"] for i in range(self.n)]
        self.out[:] = 0.0
        self.out[4] = sum(T2) / self.n
        for i in range(self.n):
            self.out[5 + 7 * i + 4] = T2[i]
            self.out[5 + 7 * i + 5] = 1.0 / self.n

    def exit_initialization_mode(self):
        from estimators import EstimatorConfigError

        try:
            self._build()
        except EstimatorConfigError as error:  # named by the FMU's variables, not the Python API's
            names = {"initial_T2": "NEKFi.T2_initial", "inv_T2_bounds": "T2_min, T2_max", "error_source": "posterior"}
            argument = error.argument.split(".")[0]
            message = f"{names.get(argument, argument)}: expected {error.expected}"
            self.log(message, status=Fmi2Status.error, category="logStatusError")
            raise ValueError(message) from None

    def _build(self):
        from estimators import MNEKF, FilterConfig, LostMembers, SecondLayer

        v = self.values
        config = FilterConfig(T1=v["T1"], Tc=v["Tc"], Ts=v["Ts"], R=v["R"],
                              Q=[v[f"Q[{i + 1}]"] for i in range(5)], P0=[v[f"P0[{i + 1}]"] for i in range(5)],
                              discretisation=CODES[int(v["discretisation"])], substeps=int(v["substeps"]),
                              inv_T2_bounds=(1.0 / v["T2_max"], 1.0 / v["T2_min"]),
                              delay=self.SETTINGS["delay"], torque_lag=v["torque_lag"], speed=self.SETTINGS["speed"])
        initial = [v[f"NEKF{i + 1}.T2_initial"] for i in range(self.n)]
        lost = self.SETTINGS["lost_members"]  # fixed at export
        layer = SecondLayer(gamma=v["gamma"], beta=v["beta"],
                            error_source="posterior" if v["posterior"] > 0.5 else "prior", error_floor=v["error_floor"],
                            lost_members=lost and LostMembers(**lost))
        self.estimator = MNEKF(config, initial, layer=layer, name=self.SETTINGS["name"])
        self.write = self.estimator.row_writer(self.out)
        self._initial_outputs()

    def do_step(self, current_time, step_size):
        Ts = self.values["Ts"]
        if abs(step_size - Ts) > 1e-9 * Ts:
            self.log(f"communication step {step_size:g} s differs from the sampling time Ts = {Ts:g} s; "
                     "this FMU steps one sample at a time", status=Fmi2Status.error, category="logStatusError")
            return False
        resets = np.array([self.values[f"NEKF{i + 1}.reset"] for i in range(self.n)]) > 0.5
        rising = resets & ~(self.previous_reset > 0.5)
        self.previous_reset = resets.astype(float)
        if rising.any():
            self.estimator.reset([int(i) + 1 for i in np.flatnonzero(rising)])
        try:
            self.write(self.values["me"], self.values["w1"])
        except Exception as exc:  # a diverged filter: the step fails with the reason
            self.log(f"{exc}", status=Fmi2Status.error, category="logStatusError")
            return False
        self.time = current_time + step_size
        return True
