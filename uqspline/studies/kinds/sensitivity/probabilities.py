"""Probabilities of a surrogate study: P(output < value) by Monte Carlo on the surrogate of the
smooth output, P(status in event) by classifiers of the status, each beside the plain frequency
in the model runs (training + validation designs) with its exact interval."""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd
import scipy.stats

from uqspline.studies.kinds.sensitivity.analyses import Evaluated, refusal
from uqspline.studies.kinds.sensitivity.config import StudyConfig, derived_seed
from uqspline.studies.kinds.sensitivity.results import SurrogateOutcome
from uqspline.uq.surrogate import ProbabilityClassifier, probability_below

__all__ = ["COLUMNS", "probabilities"]

#: Columns of ``probabilities.csv``.
COLUMNS = ["quantity", "method", "probability", "ci_low", "ci_high", "n", "note"]
RUNS = "model runs (training + validation designs)"


def _exact_ci(k: int, n: int, conf: float) -> tuple[float, float]:
    ci = scipy.stats.binomtest(k, n).proportion_ci(confidence_level=conf, method="exact")
    return float(ci.low), float(ci.high)


def _frequency_row(quantity: str, k: int, n: int, conf: float) -> dict[str, Any]:
    """The frequency in the model runs, with its Clopper-Pearson interval."""
    return {"quantity": quantity, "method": RUNS, "probability": k / n,
            **dict(zip(("ci_low", "ci_high"), _exact_ci(k, n, conf))), "n": n,
            "note": f"{k} of {n} runs; Clopper-Pearson"}


def _unavailable_row(quantity: str, method: str, note: str) -> dict[str, Any]:
    return {"quantity": quantity, "method": method, "probability": np.nan, "ci_low": np.nan, "ci_high": np.nan,
            "n": 0, "note": note}


def _below_rows(cfg: StudyConfig, name: str, value: float, s: SurrogateOutcome | None, train: Evaluated,
                val: Evaluated, seed: int) -> list[dict[str, Any]]:
    """P(name < value): in the runs, on the surrogate, and the band of its worst held-out error."""
    spec = cfg.surrogate.probability
    conf = spec.conf_level
    (_, y_t, keep_t), (_, y_v, keep_v) = train, val
    quantity = f"P({name} < {value:g})"
    runs = np.concatenate([y_t.loc[keep_t, name].to_numpy(dtype=float), y_v.loc[keep_v, name].to_numpy(dtype=float)])
    rows = [_frequency_row(quantity, int(np.sum(runs < value)), len(runs), conf)]
    if s is None or s.pce is None:
        return [*rows, _unavailable_row(quantity, "surrogate Monte Carlo", f"no surrogate: {s.refused if s else ''}")]
    est = probability_below(s.pce, value, n=spec.n, seed=seed, conf_level=conf)
    rows.append({"quantity": quantity, "method": f"surrogate Monte Carlo ({est.method})",
                 "probability": est.probability, "ci_low": est.ci_low, "ci_high": est.ci_high, "n": est.n,
                 "note": "sampling CI only (Clopper-Pearson), surrogate error not included"})
    # If the surrogate were off by at most its worst held-out error everywhere, the model's
    # probability would lie between these two (same points, shifted threshold).
    e = s.validation.max_abs_error
    lo = probability_below(s.pce, value - e, n=spec.n, seed=seed, conf_level=conf).probability
    hi = probability_below(s.pce, value + e, n=spec.n, seed=seed, conf_level=conf).probability
    rows.append({"quantity": quantity, "method": "surrogate Monte Carlo, threshold shifted by the worst "
                 "held-out error", "probability": np.nan, "ci_low": lo, "ci_high": hi, "n": est.n,
                 "note": f"band for |surrogate error| <= {e:.3g} everywhere"})
    return rows


def _classifier_row(cfg: StudyConfig, quantity: str, event: tuple[str, ...], train: Evaluated, val: Evaluated,
                    seed: int) -> dict[str, Any]:
    """P(status in event) by a classifier fitted on the training design, with its held-out
    Brier score (raises ValueError when it cannot be fitted)."""
    spec = cfg.surrogate.probability
    (t_design, y_t, keep_t), (v_design, y_v, keep_v) = train, val
    clf = ProbabilityClassifier(cfg.space, event=event, degree=spec.classifier_degree, germ=cfg.surrogate.germ,
                                failed=cfg.surrogate.failed,
                                random_state=derived_seed(cfg.design.seed, "classifier"))
    clf.fit(t_design.samples[keep_t], y_t.loc[keep_t, "status"])
    est = clf.marginal_probability(n=min(spec.n, 2**14), seed=seed, conf_level=spec.conf_level)
    p_val = clf.predict_proba(v_design.samples[keep_v])
    hit = np.isin(y_v.loc[keep_v, "status"].to_numpy(), event)
    brier = float(np.mean((p_val - hit) ** 2))
    return {"quantity": quantity, "method": f"classifier (logistic on degree-{spec.classifier_degree} "
            "PCE basis), mean over the inputs", "probability": est.probability, "ci_low": est.ci_low,
            "ci_high": est.ci_high, "n": est.n,
            "note": f"held-out Brier score {brier:.4f} (frequency {hit.mean():.4f}); CI: sampling only"}


def _event_rows(cfg: StudyConfig, event: tuple[str, ...], train: Evaluated, val: Evaluated, seed: int,
                refused: list) -> list[dict[str, Any]]:
    """P(status in event): in the runs, and by a classifier when enough training samples are in
    and out of the event."""
    (_, y_t, keep_t), (_, y_v, keep_v) = train, val
    quantity = f"P(status in {{{', '.join(event)}}})"
    pooled = pd.concat([y_t.loc[keep_t, "status"], y_v.loc[keep_v, "status"]]).to_numpy()
    rows = [_frequency_row(quantity, int(np.isin(pooled, event).sum()), len(pooled), cfg.surrogate.probability.conf_level)]
    target = np.isin(y_t.loc[keep_t, "status"].to_numpy(), event)
    n_in, n_out = int(target.sum()), int((~target).sum())
    if min(n_in, n_out) < 5:
        return [*rows, _unavailable_row(quantity, "classifier", (
            f"classifier not fitted: {n_in} of {n_in + n_out} training samples in the event "
            "(needs >= 5 in and out for 5-fold CV); the run frequency above is the estimate"))]
    try:
        rows.append(_classifier_row(cfg, quantity, event, train, val, seed))
    except ValueError as exc:
        refused.append(refusal("classifier", quantity, exc))
    return rows


def probabilities(cfg: StudyConfig, outcomes: Mapping[str, SurrogateOutcome], train: Evaluated, val: Evaluated,
                  refused: list) -> pd.DataFrame:
    """The table of ``probabilities.csv``: every ``below`` target, then every event."""
    spec = cfg.surrogate.probability
    seed = derived_seed(cfg.design.seed, "probability")
    rows = []
    for name, value in spec.below.items():
        rows += _below_rows(cfg, name, value, outcomes.get(name), train, val, seed)
    for event in spec.events:
        rows += _event_rows(cfg, event, train, val, seed, refused)
    return pd.DataFrame(rows, columns=COLUMNS)
