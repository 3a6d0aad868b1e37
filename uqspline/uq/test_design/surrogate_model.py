"""The calibration's model of a test, for candidate tests: friction at the oil flow, locking, SFD, threshold.

A candidate test is a mapping of settings: ``torque_Nm`` (N·m), ``spline_oil_flow_L_per_min``
(L/min), ``sfd_supply_pressure_Pa`` (gauge, Pa), ``max_speed_rpm`` (the ceiling of the run-up,
r/min) and ``measurement_sd_rpm`` (one sd of a measured threshold, r/min). At a parameter draw
(``mu``, ``clearance_scale``, ``sfd_gas_fraction``, ``discrepancy_sd_rpm`` of the calibration and,
for oil flows below full lubrication, the friction curve's ``mu_dry`` and
``oil_flow_decay_L_per_min``) :class:`SurrogateTestModel` gives its :class:`Prediction`:

* friction of the run: the calibration's μ is the friction of its tests, all fully lubricated
  (1.5 L/min); at a lower flow μ follows :func:`uqspline.physics.lubrication.friction_from_oil_flow`
  with that μ as μ_lub (the reading we took: the calibrated μ is the curve's lubricated end);
* P(locked): :func:`uqspline.uq.calibration.locking_probability` at γ = μT / slip threshold;
* SFD damping at the supply pressure: :func:`uqspline.uq.calibration.sfd_damping` (Eqs. 73–74);
* threshold of the slipping rotor: the calibration's :class:`ThresholdSurrogate`, evaluated by
  :class:`FastThreshold` (the same numbers, by tensor contraction), wn at γ ≥ 1 as in the
  calibration's mixture;
* noise sd: measurement, discrepancy and the surrogate's validation error in quadrature.

A parameter listed in ``frozen`` is held at the given value inside the surrogate: used for a
parameter that the full model shows not to enter (the clearance under the X0 law), so that the
surrogate's own small dependence on it, which is fitting error, is not read as information.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from uqspline.physics.lubrication import FULL_LUBRICATION_FLOW_L_PER_MIN, friction_from_oil_flow
from uqspline.uq.calibration import RigConstants, ThresholdSurrogate, locking_probability, sfd_damping
from uqspline.uq.surrogate import orthonormal_basis, pce_to_numpy_terms
from uqspline.uq.test_design.outcomes import Prediction

__all__ = ["FastThreshold", "NUISANCE", "SurrogateTestModel", "run_friction", "noise_sd_rpm"]

#: Parameters of the friction curve: needed only by tests below full lubrication.
NUISANCE = ("mu_dry", "oil_flow_decay_L_per_min")
_CHUNK = 20000


@dataclass(frozen=True, eq=False)
class FastThreshold:
    """:meth:`ThresholdSurrogate.threshold_rpm` in NumPy by tensor contraction.

    The three decrement expansions share one product basis; their coefficients are laid out as a
    dense tensor ``C[a, b, c, k]`` (degree of each input, speed k) so that a margin is three
    small contractions of the 1-D orthonormal polynomials instead of a gather over every basis
    term. The threshold is then the root, in x = wn/Ω, of the quadratic through the three
    margins, exactly as the surrogate defines it (a test checks the two agree).
    """

    surrogate: ThresholdSurrogate
    tensor: np.ndarray = field(init=False, repr=False)
    alpha: np.ndarray = field(init=False, repr=False)
    beta: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        terms = [pce_to_numpy_terms(p) for p in self.surrogate.margins]
        top = max(terms, key=lambda t: len(t.exponents))
        degree = top.exponents.max(axis=0) if len(top.exponents) else np.zeros(3, int)
        tensor = np.zeros(tuple(int(d) + 1 for d in degree) + (len(terms),))
        for k, t in enumerate(terms):
            d = t.alpha.shape[1]
            if not (np.allclose(t.alpha, top.alpha[:, :d]) and np.allclose(t.beta, top.beta[:, :d])):
                raise ValueError("the margin expansions do not share their recurrences")
            for e, c in zip(t.exponents, t.coefficients):
                tensor[tuple(e)][k] += c
        object.__setattr__(self, "tensor", tensor)
        object.__setattr__(self, "alpha", top.alpha)
        object.__setattr__(self, "beta", top.beta)

    def _polynomials(self, x: np.ndarray, dim: int) -> np.ndarray:
        """The orthonormal polynomials of input ``dim`` at ``x``: (n, degree + 1)."""
        order = np.arange(self.tensor.shape[dim])[:, None]
        return orthonormal_basis(x[:, None], order, self.alpha[dim:dim + 1], self.beta[dim:dim + 1])

    def margins(self, inputs: np.ndarray) -> np.ndarray:
        """The three log decrements at inputs (n, 3) of (friction variable, c_sfd, clearance).

        When every row has the same clearance (a frozen input), the tensor is contracted with
        its polynomials once and the rest is a two-input expansion (about ten times faster)."""
        n = inputs.shape[0]
        d0, d1, d2, nk = self.tensor.shape
        out = np.empty((n, nk))
        same = n > 0 and np.all(inputs[:, 2] == inputs[0, 2])
        if same:
            tensor = np.einsum("c,abck->abk", self._polynomials(inputs[:1, 2], 2)[0], self.tensor)
            flat, width = tensor.reshape(d0, d1 * nk), nk
        else:
            flat, width = self.tensor.reshape(d0, d1 * d2 * nk), d2 * nk
        for lo in range(0, n, _CHUNK):
            x = inputs[lo:lo + _CHUNK]
            a = (self._polynomials(x[:, 0], 0) @ flat).reshape(-1, d1, width)
            b = np.matmul(self._polynomials(x[:, 1], 1)[:, None, :], a)[:, 0]
            if not same:
                b = np.matmul(self._polynomials(x[:, 2], 2)[:, None, :], b.reshape(-1, d2, nk))[:, 0]
            out[lo:lo + _CHUNK] = b
        return out

    def threshold_rpm(self, gamma, sfd_damping_N_s_per_m, clearance_scale) -> np.ndarray:
        """Threshold speed (r/min) of the slipping rotor, arrays broadcast together."""
        sur = self.surrogate
        gamma, c, s = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in
                                            (gamma, sfd_damping_N_s_per_m, clearance_scale)))
        shape = gamma.shape
        if sur.friction_variable == "gamma":
            f = gamma
        else:
            g = np.clip(gamma, 0.0, 1.0 - 1e-9)
            f = g / np.sqrt(1.0 - g * g)
        inputs = np.stack([np.clip(f, 0.0, sur.friction_max).ravel(),
                           np.clip(c, 0.0, sur.sfd_damping_max_N_s_per_m).ravel(),
                           np.clip(s, *sur.clearance_scale_range).ravel()], axis=1)
        m = self.margins(inputs)
        return self._root(m).reshape(shape)

    def _root(self, m: np.ndarray) -> np.ndarray:
        """wn / x at the root of the quadratic through (x_k, m_k), x = wn/Ω, nearest the middle speed."""
        wn = self.surrogate.first_critical_speed_rpm
        x = wn / np.asarray(self.surrogate.speeds_rpm, dtype=float)
        h1, h3 = x[0] - x[1], x[2] - x[1]
        # m(h) = m2 + b h + a h² through the outer two points: a 2x2 system in (a, b)
        inverse = np.linalg.inv(np.array([[h1 * h1, h1], [h3 * h3, h3]]))
        rhs = np.stack([m[:, 0] - m[:, 1], m[:, 2] - m[:, 1]])
        a, b = inverse @ rhs
        disc = b * b - 4.0 * a * m[:, 1]
        crossing = (disc > 0) & (b > 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            h = -2.0 * m[:, 1] / (b + np.sqrt(np.where(crossing, disc, 1.0)))
        # no crossing near the interpolation speeds: stable when the top-speed decrement is
        # positive, else unstable from wn on
        ratio = np.where(crossing, x[1] + h, np.where(m[:, 2] > 0, 0.0, 1.0))
        ratio = np.clip(ratio, wn / self.surrogate.speed_limit_rpm, 1.0)
        return wn / ratio


def run_friction(theta: Mapping[str, Any], flow_L_per_min: float,
                  full_flow_L_per_min: float = FULL_LUBRICATION_FLOW_L_PER_MIN) -> np.ndarray:
    """μ of a run at the spline oil flow (L/min): the calibrated ``mu`` at full lubrication, the
    friction curve through (0, ``mu_dry``) and (full flow, ``mu``) below it."""
    mu = np.asarray(theta["mu"], dtype=float)
    if flow_L_per_min >= full_flow_L_per_min:
        return mu
    dry = np.maximum(np.asarray(theta["mu_dry"], dtype=float), mu)   # oil never raises the friction
    return np.asarray(friction_from_oil_flow(flow_L_per_min, theta["oil_flow_decay_L_per_min"], dry, mu,
                                             full_flow_L_per_min), dtype=float)


def noise_sd_rpm(theta: Mapping[str, Any], measurement_sd_rpm, surrogate_sd_rpm: float = 0.0) -> np.ndarray:
    """sd of a measured threshold (r/min): measurement, discrepancy and surrogate error in quadrature."""
    disc = np.asarray(theta.get("discrepancy_sd_rpm", 0.0), dtype=float)
    return np.sqrt(np.asarray(measurement_sd_rpm, dtype=float) ** 2 + disc**2 + surrogate_sd_rpm**2)


@dataclass(frozen=True, eq=False)
class SurrogateTestModel:
    """The outcome model of a candidate test on the calibration's surrogate (module docstring).

    Attributes
    ----------
    surrogate : the calibration's threshold surrogate (X0 law).
    constants : the rig's numbers (wn, slip threshold, SFD of Eqs. 73–74).
    locking_sd_log : scatter of the slip threshold (the calibration's ``locking_sd_log``).
    surrogate_sd_rpm : the surrogate error added to the noise (default: its validation RMSE).
    frozen : parameter → value held inside the surrogate (e.g. ``{"clearance_scale": 1.0}``).
    full_flow_L_per_min : oil flow of full lubrication, L/min.
    """

    surrogate: ThresholdSurrogate
    constants: RigConstants
    locking_sd_log: float = 0.05
    surrogate_sd_rpm: float | None = None
    frozen: Mapping[str, float] = field(default_factory=dict)
    full_flow_L_per_min: float = FULL_LUBRICATION_FLOW_L_PER_MIN
    fast: FastThreshold = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "fast", FastThreshold(self.surrogate))
        if self.surrogate_sd_rpm is None:
            object.__setattr__(self, "surrogate_sd_rpm", float(self.surrogate.validation.get("rmse_rpm", 0.0)))
        unknown = sorted(set(self.frozen) - {"clearance_scale", "sfd_gas_fraction"})
        if unknown:
            raise ValueError(f"frozen must name model parameters, got {unknown}")

    @property
    def limit_rpm(self) -> float:
        """Threshold reported by a rotor with none below the speed limit, r/min."""
        return float(self.surrogate.speed_limit_rpm)

    def uses_nuisance(self, test: Mapping[str, Any]) -> bool:
        """Whether the test's outcome depends on the friction curve (oil flow below full)."""
        return float(test["spline_oil_flow_L_per_min"]) < self.full_flow_L_per_min

    def predict(self, theta: Mapping[str, Any], test: Mapping[str, Any]) -> Prediction:
        """The :class:`Prediction` of ``test`` at the draws ``theta`` (arrays of one shape)."""
        mu = run_friction(theta, float(test["spline_oil_flow_L_per_min"]), self.full_flow_L_per_min)
        torque = float(test["torque_Nm"])
        gamma = mu * torque / self.constants.slip_threshold_Nm
        p_locked = locking_probability(mu, torque, self.constants, self.locking_sd_log)
        c_sfd = sfd_damping(np.asarray(self.frozen.get("sfd_gas_fraction", theta["sfd_gas_fraction"]), float),
                            float(test["sfd_supply_pressure_Pa"]), self.constants)
        scale = np.asarray(self.frozen.get("clearance_scale", theta["clearance_scale"]), dtype=float)
        threshold = self.fast.threshold_rpm(gamma, c_sfd, scale)
        if self.constants.analytic_locking:
            threshold = np.where(gamma >= 1.0, self.constants.first_critical_speed_rpm, threshold)
        sd = noise_sd_rpm(theta, test["measurement_sd_rpm"], self.surrogate_sd_rpm)
        return Prediction(threshold, sd * np.ones_like(threshold), p_locked * np.ones_like(threshold))
