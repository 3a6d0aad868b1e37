"""The risk study's surrogate and ranking: a classifier of "unstable up to MCOS", its estimates
per map level, its Sobol' indices, and the Sobol' table of a sensitivity study when there is one.

The classifier (:class:`uqspline.uq.surrogate.ProbabilityClassifier`) is trained on the stage-1
runs over the prior (or posterior) × the envelope; its estimates carry their sampling interval
only, and the page shows its disagreement with the Monte Carlo cells as its own error.
"""
from __future__ import annotations

import hashlib
import math
import time
import warnings
from collections.abc import Mapping, MutableMapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats

from uqspline.report.sections.risk_results import SensitivityResult
from uqspline.studies.kinds.risk.plan import surrogate_space, unstable
from uqspline.studies.store import FAILED
from uqspline.uq.designs import space_design
from uqspline.uq.inputs import InputSpace
from uqspline.uq.risk.config import InputSource, RiskConfig

__all__ = ["Surrogate", "fit_surrogate", "read_sensitivity", "surrogate_cell", "surrogate_sobol"]


@dataclass(frozen=True, eq=False)
class Surrogate:
    """The fitted classifier (None when there is none), its input space and the page's note."""

    classifier: Any = None
    space: InputSpace | None = None
    note: str = ""


def _classifier_rows(runs: pd.DataFrame, space: InputSpace, mcos: float, max_rows: int, seed: int
                     ) -> tuple[pd.DataFrame, np.ndarray]:
    """Training rows of the classifier: the stage-1 runs of the reference, map and envelope
    blocks (the confirmation samples only repeat 'stable' at a few levels), at most ``max_rows``
    of them drawn at random: the cross-validated logistic fit grows faster than linearly."""
    ok = runs[(runs["status"] != FAILED) & (runs["block"] != "critical") & (runs["stage"] == 1)]
    if len(ok) > max_rows:
        ok = ok.iloc[np.sort(np.random.default_rng(seed).choice(len(ok), max_rows, replace=False))]
    return ok[space.names].reset_index(drop=True), unstable(ok, mcos)


def _fit(cfg: RiskConfig, space: InputSpace, runs: pd.DataFrame, seed: int) -> Surrogate:
    from uqspline.uq.surrogate import ProbabilityClassifier

    x, y = _classifier_rows(runs, space, cfg.max_continuous_speed_rpm, cfg.surrogate_max_training_runs, seed)
    status = np.where(y, "ok", "stable_in_range")
    classifier = ProbabilityClassifier(space, event="ok", degree=cfg.surrogate_degree, germ="uniform",
                                       cv=cfg.surrogate_cv, random_state=seed % (2 ** 31)).fit(x, status)
    note = (f"Surrogate: uqspline.uq.surrogate.ProbabilityClassifier (logistic regression on a degree-"
            f"{cfg.surrogate_degree} Legendre basis of the inputs' uniform scores, regularisation by "
            f"{cfg.surrogate_cv}-fold cross-validated log-loss) trained on {len(x)} stage-1 runs "
            f"(reference, maps and envelope) for the event 'unstable up to MCOS'; inputs "
            f"{', '.join(space.names)}.")
    return Surrogate(classifier, space, note)


def fit_surrogate(cfg: RiskConfig, study: Any, source: InputSource, runs: pd.DataFrame, seed: int,
                  timings: MutableMapping[str, float]) -> Surrogate:
    """The classifier of "unstable up to MCOS" over the inputs × the envelope settings (none
    without an envelope, or when the fit fails: the note says why)."""
    if not cfg.surrogate:
        return Surrogate()
    if not cfg.envelope:
        return Surrogate(note="No surrogate: risk.envelope is empty (the classifier needs the settings' ranges).")
    t = time.perf_counter()
    space = None
    try:
        space = surrogate_space(study.inputs, source, cfg.envelope)
        fitted = _fit(cfg, space, runs, seed)
    except ValueError as exc:
        fitted = Surrogate(None, space, f"No surrogate: {exc}")
    timings["surrogate_fit_s"] = time.perf_counter() - t
    return fitted


def surrogate_cell(surrogate: Surrogate, fixed: Mapping[str, float], n: int, seed: int, confidence: float,
                   ranges: Mapping[str, tuple[float, float]] | None = None) -> dict[str, float]:
    """Mean of the classifier's P over ``n`` Sobol' samples of its space with ``fixed`` settings
    (or the settings drawn over ``ranges``), with a normal-approximation interval of that mean
    (sampling error only: the classifier's own error is not in it)."""
    space = surrogate.space
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="The balance properties of Sobol")  # n = 10^5 is fine
        samples = space_design(space, n, method="sobol", seed=seed).samples
    for name, value in fixed.items():
        samples[name] = float(value)
    for name, (a, b) in (ranges or {}).items():
        samples[name] = a + (b - a) * (samples[name] - space[name].support[0]) / (
            space[name].support[1] - space[name].support[0])
    p = surrogate.classifier.predict_proba(samples)
    half = stats.norm.ppf(0.5 + confidence / 2) * p.std(ddof=1) / math.sqrt(n)
    m = float(p.mean())
    return {"surrogate_p": m, "surrogate_lower": max(0.0, m - half), "surrogate_upper": min(1.0, m + half),
            "surrogate_n": n}


class _ClassifierModel:
    """A model for :func:`uqspline.uq.sensitivity.sobol_analysis`: the classifier's P(unstable up
    to MCOS | inputs)."""

    def __init__(self, classifier):
        self.classifier = classifier

    def __call__(self, samples: pd.DataFrame) -> pd.DataFrame:
        p = self.classifier.predict_proba(samples)
        return pd.DataFrame({"p_unstable": p, "status": "ok", "message": ""}, index=samples.index)


def surrogate_sobol(cfg: RiskConfig, surrogate: Surrogate, seed: int, timings: MutableMapping[str, float]
                    ) -> pd.DataFrame | None:
    """Sobol' indices (``input, S1, S1_conf, ST, ST_conf``, ranked by ST) of the classifier's
    P(unstable up to MCOS | inputs); None without a classifier or with correlated inputs."""
    if surrogate.classifier is None or not surrogate.space.is_independent:
        return None
    from uqspline.uq.sensitivity import sobol_analysis

    t = time.perf_counter()
    result = sobol_analysis(_ClassifierModel(surrogate.classifier), surrogate.space, "p_unstable", cfg.sobol_n_base,
                            seed=seed)
    timings["sobol_s"] = time.perf_counter() - t
    return (result.indices["p_unstable"].reset_index(names="input").sort_values("ST", ascending=False)
            .reset_index(drop=True))


def read_sensitivity(folder: Path, shown: Any) -> SensitivityResult | None:
    """The Sobol' table of a sensitivity study (``uqspline.studies.kinds.sensitivity``):
    ``sobol_indices.csv`` with columns ``output, parameter, S1, S1_conf, ST, ST_conf``, per output
    ranked by the total index; ``shown(path)`` is how the page names a file."""
    path = folder / "sobol_indices.csv"
    if not path.is_file():
        return None
    table = pd.read_csv(path)
    if not {"output", "parameter", "ST"} <= set(table.columns):
        return None
    inputs_csv = path.parent / "inputs.csv"
    their_inputs = (", ".join(pd.read_csv(inputs_csv).iloc[:, 0].astype(str)) if inputs_csv.is_file()
                    else "see its inputs.csv")
    by_output = tuple((output, rows.sort_values("ST", ascending=False).reset_index(drop=True))
                      for output, rows in table.groupby("output", sort=False))
    return SensitivityResult(shown(path), path.name, hashlib.sha256(path.read_bytes()).hexdigest(), their_inputs,
                             by_output)
