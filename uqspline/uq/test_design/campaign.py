"""The simulated campaign: do the plan's tests teach more than random tests or the paper's matrix?

Per replication a synthetic truth is drawn from the knowledge; k tests are chosen three ways —
``plan`` (the greedy plan, the same for every replication: it does not know the truth),
``random`` (k distinct tests drawn uniformly from the eligible candidates) and ``paper`` (the
reference tests, e.g. Table 4's torque series) — the truth's outcomes at them are simulated
(thresholds from the full model, the likelihood's noise and locking), and the knowledge is
updated by importance weights (the likelihood on the surrogate test model; the truth's own draw
left out). What is compared is how much the posterior shrinks: the sd of log μ and of logit β0,
and the Gaussian entropy of the pair, against the knowledge before the campaign.
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd

from uqspline.uq.calibration import RigConstants
from uqspline.uq.test_design.full_model import tabulated_predictions
from uqspline.uq.test_design.knowledge import Knowledge, to_coordinate
from uqspline.uq.test_design.outcomes import Outcomes, log_likelihood, simulate

__all__ = ["STRATEGIES", "campaign_design", "campaign_outcomes", "campaign_posteriors", "campaign_summary"]

STRATEGIES = ("plan", "random", "paper")
#: The parameters whose shrinkage is compared, with their coordinate.
COMPARED = ("mu", "sfd_gas_fraction")


def campaign_design(knowledge: Knowledge, plan_tests: Sequence[int], reference_tests: Sequence[int],
                    eligible: Sequence[int], replications: int, seed: int) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The truths (rows of the knowledge, column ``truth`` = their index) and the tests of each
    (replication, strategy): rows ``replication, strategy, slot, test``."""
    k = len(reference_tests)
    if len(plan_tests) != k:
        raise ValueError(f"the plan has {len(plan_tests)} tests, the reference {k}: compare equal numbers")
    if len(eligible) < k:
        raise ValueError(f"{len(eligible)} eligible tests cannot give {k} distinct random ones")
    rng = np.random.default_rng(seed)
    index = rng.choice(knowledge.n, replications, replace=False)
    truths = knowledge.draws.iloc[index].reset_index(drop=True).assign(truth=index)
    rows = []
    for r in range(replications):
        chosen = {"plan": list(plan_tests), "random": list(rng.choice(eligible, k, replace=False)),
                  "paper": list(reference_tests)}
        for strategy in STRATEGIES:
            rows += [{"replication": r, "strategy": strategy, "slot": s, "test": int(t)}
                     for s, t in enumerate(chosen[strategy])]
    return truths, pd.DataFrame(rows)


def campaign_outcomes(design: pd.DataFrame, truths: pd.DataFrame, thresholds: np.ndarray, tests: pd.DataFrame,
                      constants: RigConstants, *, locking_sd_log: float, full_flow_L_per_min: float, limit_rpm: float,
                      seed: int, locking_observed: bool = False) -> list[Outcomes]:
    """The truth's outcome of every design row: its full-model threshold there (``thresholds``,
    one per row, r/min), the likelihood's locking and noise (no surrogate error)."""
    rng = np.random.default_rng(seed)
    out = []
    for row, thr in zip(design.itertuples(index=False), thresholds):
        truth = truths.iloc[[row.replication]].reset_index(drop=True)
        one = tests.iloc[[row.test]].reset_index(drop=True)
        pred = tabulated_predictions(truth, np.array([[thr]]), one, np.array([0]), constants, locking_sd_log,
                                     full_flow_L_per_min)[0]
        ceiling = float(one["max_speed_rpm"].iloc[0])
        out.append(simulate(pred, ceiling, limit_rpm, rng.random(1), rng.standard_normal(1), locking_observed))
    return out


def _spread(knowledge: Knowledge, weights: np.ndarray) -> dict[str, float]:
    """Weighted sd of each compared parameter's coordinate and the Gaussian entropy of the pair."""
    coords = np.stack([to_coordinate(v, knowledge.draws[v].to_numpy(dtype=float)) for v in COMPARED])
    cov = np.atleast_2d(np.cov(coords, aweights=weights))
    out = {f"sd_{v}": float(np.sqrt(cov[i, i])) for i, v in enumerate(COMPARED)}
    sign, logdet = np.linalg.slogdet(2 * np.pi * np.e * cov)
    out["entropy"] = 0.5 * float(logdet)
    return out


def campaign_posteriors(design: pd.DataFrame, outcomes: Sequence[Outcomes], truths: pd.DataFrame,
                        knowledge: Knowledge, model: Any, tests: pd.DataFrame,
                        locking_observed: bool = False) -> pd.DataFrame:
    """One row per (replication, strategy): the posterior's spread (``sd_mu``,
    ``sd_sfd_gas_fraction`` in their coordinates, ``entropy``), its importance ESS and the
    ratios to the knowledge before the campaign (``sd_ratio_*``, ``entropy_change``)."""
    cols = knowledge.columns()
    records = tests.to_dict("records")
    cache: dict[int, Any] = {}
    before = _spread(knowledge, np.ones(knowledge.n))
    rows = []
    for (rep, strategy), sub in design.groupby(["replication", "strategy"], sort=False):
        log_w = np.zeros(knowledge.n)
        for i in sub.index:
            t = int(design.at[i, "test"])
            if t not in cache:
                cache[t] = model.predict(cols, records[t])
            log_w += log_likelihood(outcomes[i], cache[t], float(records[t]["max_speed_rpm"]), model.limit_rpm,
                                    locking_observed)
        log_w[int(truths.at[rep, "truth"])] = -np.inf
        w = np.exp(log_w - log_w.max())
        w /= w.sum()
        after = _spread(knowledge, w)
        row = {"replication": int(rep), "strategy": strategy, "ess": float(1.0 / np.sum(w * w)), **after}
        row.update({f"sd_ratio_{v}": after[f"sd_{v}"] / before[f"sd_{v}"] for v in COMPARED})
        row["entropy_change"] = after["entropy"] - before["entropy"]
        rows.append(row)
    return pd.DataFrame(rows)


def campaign_summary(results: pd.DataFrame) -> pd.DataFrame:
    """Per strategy: the mean sd ratios and entropy change over the replications; then the plan
    against the others (ratio of the mean sd ratios: below 1, the plan shrinks more; difference of
    the mean entropy changes: below 0, the plan's posterior is smaller)."""
    mean = results.groupby("strategy", sort=False)[[f"sd_ratio_{v}" for v in COMPARED] + ["entropy_change", "ess"]].mean()
    rows = [{"comparison": s, **mean.loc[s].to_dict(), "replications": int((results.strategy == s).sum())}
            for s in STRATEGIES if s in mean.index]
    for other in ("random", "paper"):
        if other in mean.index and "plan" in mean.index:
            row = {"comparison": f"plan / {other}", "replications": int((results.strategy == "plan").sum())}
            row.update({f"sd_ratio_{v}": mean.at["plan", f"sd_ratio_{v}"] / mean.at[other, f"sd_ratio_{v}"]
                        for v in COMPARED})
            row["entropy_change"] = mean.at["plan", "entropy_change"] - mean.at[other, "entropy_change"]
            rows.append(row)
    return pd.DataFrame(rows)
