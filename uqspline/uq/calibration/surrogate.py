"""The calibration's surrogate: PCEs of the log decrement at three speeds, threshold by quadratic root.

:class:`ThresholdSurrogate` gives the threshold speed of the slipping rotor from polynomial chaos
expansions of the first forward mode's log decrement (smooth in the parameters, unlike the
threshold itself), in NumPy or PyTensor (for NUTS); :func:`fit_threshold_surrogate` fits it on a
Latin hypercube of forward runs and :func:`validate_surrogate` checks it against the full model
at (parameter draw, test) pairs.
"""
from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from uqspline.forward import forward
from uqspline.rig import Rig
from uqspline.util.atomic import atomic_write_json
from uqspline.uq.calibration.constants import RigConstants, forward_samples, sfd_damping
from uqspline.uq.calibration.data import CalibrationData
from uqspline.uq.inputs import InputSpace, UncertainParameter

__all__ = ["FRICTION_VARIABLES", "ThresholdSurrogate", "check_surrogate_options", "fit_threshold_surrogate",
           "validate_surrogate"]

FRICTION_VARIABLES = ("x0_factor", "gamma")


def _switch(xp):
    return np.where if xp is np else xp.switch


def _friction_variable(gamma, kind: str, xp=np):
    """The surrogate's friction input: ``x0_factor`` = γ/√(1−γ²), to which CL of the X0 law is
    proportional (so the decrements are nearly linear in it), or γ itself."""
    if kind == "gamma":
        return gamma
    g = xp.clip(gamma, 0.0, 1.0 - 1e-9)
    return g / xp.sqrt(1.0 - g * g)


def _gamma_of(f, kind: str):
    f = np.asarray(f, dtype=float)
    return f if kind == "gamma" else f / np.sqrt(1.0 + f * f)


@dataclass(frozen=True, eq=False)
class ThresholdSurrogate:
    """Threshold speed of the slipping rotor from PCEs of the first forward mode's log decrement.

    The decrement δ(Ω) of the mode the spline friction destabilises is smooth in (γ, c_sfd,
    clearance) and, above wn, nearly quadratic in x = wn/Ω (with the X0 law the friction
    cross-coupling Ω·CL does not depend on Ω, so the whirl damping is affine in 1/Ω). Three PCEs
    give δ at three speeds; the threshold is the root of the quadratic through them, clipped to
    [wn, ``speed_limit_rpm``] (the upper end: no threshold below the limit, stable).

    Use :func:`fit_threshold_surrogate` to build one.

    Attributes
    ----------
    first_critical_speed_rpm : wn.
    speeds_rpm : the three speeds, ascending.
    margins : the three fitted :class:`uqspline.uq.surrogate.PolynomialChaos`.
    friction_variable : ``x0_factor`` or ``gamma`` (see :func:`_friction_variable`).
    friction_max, sfd_damping_max_N_s_per_m, clearance_scale_range : training box; inputs
        outside it are clipped to it (the region beyond has negligible likelihood: documented).
    speed_limit_rpm : threshold reported for a rotor with none below it.
    amplitude_law : the model form it was fitted to.
    validation : filled by :func:`validate_surrogate` (``rmse_rpm`` is added to the noise).
    """

    first_critical_speed_rpm: float
    speeds_rpm: tuple[float, float, float]
    margins: tuple
    friction_variable: str
    friction_max: float
    sfd_damping_max_N_s_per_m: float
    clearance_scale_range: tuple[float, float]
    speed_limit_rpm: float
    amplitude_law: str
    validation: Mapping[str, float] = field(default_factory=dict)

    def threshold_rpm(self, gamma, sfd_damping_N_s_per_m, clearance_scale, xp=np):
        """Threshold speed (r/min) of the slipping rotor; arrays of equal shape (n,) in, (n,) out.

        ``xp = pytensor.tensor`` builds the same expression symbolically (for NUTS). Locking is
        not handled here (see :func:`build_model`).
        """
        from uqspline.uq.surrogate import orthonormal_basis

        where = _switch(xp)
        wn = self.first_critical_speed_rpm
        f = xp.clip(_friction_variable(gamma, self.friction_variable, xp), 0.0, self.friction_max)
        c = xp.clip(sfd_damping_N_s_per_m, 0.0, self.sfd_damping_max_N_s_per_m)
        s = xp.clip(clearance_scale, *self.clearance_scale_range)
        g = xp.stack([f, c, s], axis=1)
        exps, alpha, beta, coef = self._stacked_terms()
        m = orthonormal_basis(g, exps, alpha, beta, xp=xp)
        m = m @ coef if xp is np else xp.dot(m, coef)
        m1, m2, m3 = m[:, 0], m[:, 1], m[:, 2]
        x1, x2, x3 = (wn / v for v in self.speeds_rpm)
        # Newton form of the quadratic through (x_k, m_k), expanded about x2:
        # m(x) = m2 + b h + a h², h = x - x2.
        a = ((m1 - m2) / (x1 - x2) - (m2 - m3) / (x2 - x3)) / (x1 - x3)
        b = (m2 - m3) / (x2 - x3) + a * (x2 - x3)
        disc = b * b - 4.0 * a * m2
        ok = (disc > 0) & (b > 0)
        # The root nearest x2 in the cancellation-free form; guarded so that the branch not
        # taken has finite values and gradients.
        h = -2.0 * m2 / xp.maximum(b + xp.sqrt(xp.maximum(disc, 1e-30)), 1e-12)
        # No crossing near the interpolation speeds: stable if the decrement is positive at
        # the top speed, else unstable from wn on.
        x = where(ok, x2 + h, where(m3 > 0, 0.0, 1.0))
        x = xp.clip(x, wn / self.speed_limit_rpm, 1.0)
        return wn / x

    def _stacked_terms(self):
        """The three expansions on one basis: the multi-indices and recurrences of the
        highest-degree one (total-degree sets are nested, the recurrences of a lower degree are
        a prefix) and a coefficient matrix (P, 3), so that PyTensor builds one basis, not three."""
        from uqspline.uq.surrogate import pce_to_numpy_terms

        terms = [pce_to_numpy_terms(p) for p in self.margins]
        top = max(terms, key=lambda t: len(t.exponents))
        index = {tuple(e): i for i, e in enumerate(top.exponents)}
        coef = np.zeros((len(top.exponents), len(terms)))
        for k, t in enumerate(terms):
            d = t.alpha.shape[1]
            if not (np.allclose(t.alpha, top.alpha[:, :d]) and np.allclose(t.beta, top.beta[:, :d])):
                raise ValueError("the margin expansions do not share their recurrences (different input spaces)")
            for e, c in zip(t.exponents, t.coefficients):
                coef[index[tuple(e)], k] = c
        return top.exponents, top.alpha, top.beta, coef

    def to_dict(self) -> dict[str, Any]:
        return {"first_critical_speed_rpm": self.first_critical_speed_rpm, "speeds_rpm": list(self.speeds_rpm),
                "friction_variable": self.friction_variable, "friction_max": self.friction_max,
                "sfd_damping_max_N_s_per_m": self.sfd_damping_max_N_s_per_m,
                "clearance_scale_range": list(self.clearance_scale_range),
                "speed_limit_rpm": self.speed_limit_rpm, "amplitude_law": self.amplitude_law,
                "validation": dict(self.validation),
                "pce_degrees": [int(p.degree_) for p in self.margins],
                "pce_loo_errors": [float(p.loo_error_) for p in self.margins]}

    def save(self, folder: str | Path) -> Path:
        """Write ``threshold_surrogate.json`` and one PCE JSON per speed into ``folder``."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        for k, p in enumerate(self.margins):
            p.save(folder / f"margin_pce_{k}.json")
        return atomic_write_json(self.to_dict(), folder / "threshold_surrogate.json")

    @classmethod
    def load(cls, folder: str | Path) -> "ThresholdSurrogate":
        from uqspline.uq.surrogate import PolynomialChaos

        folder = Path(folder)
        doc = json.loads((folder / "threshold_surrogate.json").read_text())
        pces = tuple(PolynomialChaos.load(folder / f"margin_pce_{k}.json") for k in range(3))
        return cls(doc["first_critical_speed_rpm"], tuple(doc["speeds_rpm"]), pces, doc["friction_variable"],
                   doc["friction_max"], doc["sfd_damping_max_N_s_per_m"], tuple(doc["clearance_scale_range"]),
                   doc["speed_limit_rpm"], doc["amplitude_law"], doc.get("validation", {}))


def fit_threshold_surrogate(rig: Rig, constants: RigConstants, *, speeds_rpm=(3400.0, 4200.0, 6000.0),
                            n_train: int = 400, friction_variable: str = "x0_factor", friction_max: float = 5.0,
                            sfd_damping_max_N_s_per_m: float = 200.0, clearance_scale_range=(0.4, 2.5),
                            speed_limit_rpm: float = 9000.0, degree: Sequence[int] = tuple(range(1, 9)),
                            reference_torque_Nm: float = 1.0, seed: int = 0) -> ThresholdSurrogate:
    """Fit the three decrement PCEs on a Latin hypercube over (friction variable, c_sfd,
    clearance scale): ``3 × n_train`` forward runs.

    The friction enters the forward runs through μ = γ·slip_threshold/T at a reference torque:
    T enters the model only through μT (Eqs. 22, 26, 31, 72) and through the tooth deflection
    of δ0 (Eq. 32), a few nanometres against a clearance of 50 µm; :func:`validate_surrogate`
    checks the surrogate at the real (μ, T) pairs of the tests.

    Raises
    ------
    ValueError
        Bad settings, or a first critical speed that varies over the design (the root in
        wn/Ω assumes one wn).
    """
    from uqspline.uq.designs import latin_hypercube

    speeds, (lo_s, hi_s) = check_surrogate_options(speeds_rpm, speed_limit_rpm, friction_variable, friction_max,
                                                   clearance_scale_range)
    wn = constants.first_critical_speed_rpm
    if speeds[0] <= wn:
        raise ValueError(f"speeds_rpm must lie above the first critical speed {wn:.1f} r/min, got {speeds}")
    space = InputSpace((
        UncertainParameter("friction", "uniform", {"lower": 0.0, "upper": float(friction_max)}),
        UncertainParameter("sfd_damping_N_s_per_m", "uniform", {"lower": 0.0, "upper": float(sfd_damping_max_N_s_per_m)}),
        UncertainParameter("clearance_scale", "uniform", {"lower": lo_s, "upper": hi_s}),
    ))
    design = latin_hypercube(space, int(n_train), seed=seed).samples
    gamma = _gamma_of(design["friction"], friction_variable)
    samples = forward_samples(constants, gamma * constants.slip_threshold_Nm / reference_torque_Nm,
                              reference_torque_Nm, design["clearance_scale"], 0.0,
                              damping_N_s_per_m=design["sfd_damping_N_s_per_m"])
    speed_range = (constants.speed_range_rpm[0], speed_limit_rpm)
    pces = tuple(_fit_margin(rig, space, design, samples, v, speed_range, wn, degree) for v in speeds)
    return ThresholdSurrogate(wn, speeds, pces, friction_variable, float(friction_max),
                              float(sfd_damping_max_N_s_per_m), (lo_s, hi_s), float(speed_limit_rpm),
                              constants.amplitude_law)


def check_surrogate_options(speeds_rpm, speed_limit_rpm: float, friction_variable: str, friction_max: float,
                            clearance_scale_range) -> tuple[tuple[float, ...], tuple[float, float]]:
    """The settings of :func:`fit_threshold_surrogate` that need no rig: three ascending speeds
    below ``speed_limit_rpm``, a known friction variable (``gamma`` below 1) and a positive
    clearance interval. Returns the speeds and the interval as floats; raises ``ValueError``."""
    speeds = tuple(float(v) for v in speeds_rpm)
    if len(speeds) != 3 or not speeds[0] < speeds[1] < speeds[2]:
        raise ValueError(f"speeds_rpm must be three ascending speeds, got {speeds_rpm!r}")
    if not speed_limit_rpm > speeds[2]:
        raise ValueError(f"speed_limit_rpm must exceed the top interpolation speed {speeds[2]}, got {speed_limit_rpm}")
    if friction_variable not in FRICTION_VARIABLES:
        raise ValueError(f"friction_variable must be one of {FRICTION_VARIABLES}, got {friction_variable!r}")
    lo_s, hi_s = (float(v) for v in clearance_scale_range)
    if not 0 < lo_s < hi_s:
        raise ValueError(f"clearance_scale_range must be 0 < lower < upper, got {clearance_scale_range!r}")
    if friction_variable == "gamma" and not friction_max < 1:
        raise ValueError(f"friction_max of the gamma variable must be < 1 (slipping), got {friction_max}")
    return speeds, (lo_s, hi_s)


def _fit_margin(rig: Rig, space: InputSpace, design: pd.DataFrame, samples: pd.DataFrame, speed_rpm: float,
                speed_range_rpm: tuple[float, float], wn: float, degree: Sequence[int]):
    """The PCE of the log decrement at one speed (refusing failed runs and a varying wn)."""
    from uqspline.uq.surrogate import PolynomialChaos

    out = forward(rig, samples, operating_speed_rpm=speed_rpm, speed_range_rpm=speed_range_rpm)
    failed = out["status"] == "failed"
    if failed.any():
        raise ValueError(f"{int(failed.sum())} forward runs of the surrogate design failed: "
                         f"{out.loc[failed, 'message'].iloc[0]}")
    spread = np.ptp(out["first_critical_speed_rpm"].to_numpy())
    if spread > 1e-6 * wn:
        raise ValueError(f"the first critical speed varies by {spread:.3g} r/min over the design; "
                         "the surrogate's root in wn/Omega needs one wn")
    # The first forward mode's log decrement: smooth, and the mode whose root is the threshold
    # on the rigs this surrogate is for; validate_surrogate checks the thresholds it implies
    # against the full model's, which watches every mode.
    margin = out["first_forward_log_decrement"].rename(f"log_decrement_{speed_rpm:g}rpm")
    return PolynomialChaos(space, degree=tuple(degree)).fit(design, margin)


def validate_surrogate(surrogate: ThresholdSurrogate, rig: Rig, constants: RigConstants, data: CalibrationData,
                       parameters: pd.DataFrame, relevant_rpm: tuple[float, float] | None = None) -> tuple[dict, pd.DataFrame]:
    """The surrogate against the full forward model at (parameter draw, test) pairs.

    Parameters
    ----------
    parameters : rows of ``mu, clearance_scale, sfd_gas_fraction`` (e.g. prior draws); each
        row is evaluated at every test condition where it slips (locked pairs are skipped:
        both say "no threshold").
    relevant_rpm : the band of full-model thresholds where the error is measured (default:
        wn to the highest tested speed + 1000 r/min: where the likelihood is sensitive).

    Returns
    -------
    (metrics, table)
        ``rmse_rpm`` (the error added to the noise), ``max_abs_error_rpm``, ``n``,
        ``stable_disagreement`` (fraction of pairs where one says "threshold below the highest
        tested speed" and the other not), and one row per pair.
    """
    wn = constants.first_critical_speed_rpm
    if relevant_rpm is None:
        relevant_rpm = (wn, float(np.max(data.max_tested_speed_rpm)) + 1000.0)
    rows = []
    for i in range(data.n):
        p = parameters
        gamma = p["mu"].to_numpy() * data.torque_Nm[i] / constants.slip_threshold_Nm
        keep = gamma < 1 if constants.analytic_locking else np.ones(len(p), bool)
        if not keep.any():
            continue
        q = p[keep]
        rows.append(pd.DataFrame({"test_id": data.test_id[i], "mu": q["mu"].to_numpy(),
                                  "torque_Nm": data.torque_Nm[i],
                                  "clearance_scale": q["clearance_scale"].to_numpy(),
                                  "sfd_gas_fraction": q["sfd_gas_fraction"].to_numpy(),
                                  "supply": data.sfd_supply_pressure_gauge_Pa[i]}))
    pairs = pd.concat(rows, ignore_index=True)
    samples = forward_samples(constants, pairs["mu"], pairs["torque_Nm"], pairs["clearance_scale"],
                              pairs["supply"], gas_fraction=pairs["sfd_gas_fraction"])
    out = forward(rig, samples, speed_range_rpm=(constants.speed_range_rpm[0], surrogate.speed_limit_rpm))
    model = np.where(out["censored"].to_numpy(), surrogate.speed_limit_rpm, out["threshold_speed_rpm"].to_numpy())
    model = np.where(out["status"].to_numpy() == "failed", np.nan, model)
    c = sfd_damping(pairs["sfd_gas_fraction"].to_numpy(), pairs["supply"].to_numpy(), constants)
    gamma = pairs["mu"].to_numpy() * pairs["torque_Nm"].to_numpy() / constants.slip_threshold_Nm
    sur = surrogate.threshold_rpm(gamma, c, pairs["clearance_scale"].to_numpy())
    table = pairs.drop(columns="supply").assign(sfd_damping_N_s_per_m=c, friction_torque_ratio=gamma,
                                                threshold_model_rpm=model, threshold_surrogate_rpm=sur,
                                                error_rpm=sur - model)
    band = (model >= relevant_rpm[0]) & (model <= relevant_rpm[1])
    err = (sur - model)[band]
    top = float(np.max(data.max_tested_speed_rpm))
    metrics = {
        "rmse_rpm": float(np.sqrt(np.mean(err**2))) if err.size else float("nan"),
        "max_abs_error_rpm": float(np.max(np.abs(err))) if err.size else float("nan"),
        "n": int(err.size),
        "n_pairs": int(len(table)),
        "stable_disagreement": float(np.mean((model > top) != (sur > top))),
        "band_rpm": [float(relevant_rpm[0]), float(relevant_rpm[1])],
        "failed": int(np.isnan(model).sum()),
    }
    return metrics, table
