"""The two-part reproduction scorecard of the paper_figures study: predictions (can fail) and
consistency checks (hold by tuning or construction) counted apart, and the locking statements
classed by the variant's slip criterion, on small hand-made tables (no model run)."""
import math

import pandas as pd
import pytest

from uqspline.report.sections.paper_figures import headline, scorecard
from uqspline.studies.kinds.paper_figures import CONSISTENCY, PREDICTION, VariantResult, _locking_kind


def _statements():
    rows = [("A", "shape", PREDICTION, True, math.nan), ("A", "Table 4: 1 N·m threshold", PREDICTION, False, -0.071),
            ("A", "tuned", CONSISTENCY, True, 0.0), ("A", "locked", CONSISTENCY, True, math.nan),
            ("B", "shape", PREDICTION, False, math.nan), ("B", "Table 4: 1 N·m threshold", PREDICTION, True, -0.022),
            ("B", "tuned", CONSISTENCY, True, 0.0), ("B", "locked", PREDICTION, False, math.nan)]
    return pd.DataFrame([{"variant": v, "statement": s, "kind": k, "reproduced": r, "model_value": "-",
                          "relative_error": e, "why": "-"} for v, s, k, r, e in rows])


def test_scorecard_counts_predictions_and_consistency_checks_apart():
    """Each variant's predictions and consistency checks are counted separately, per the row's
    own kind, and the Table 4 prediction at 1 N·m carries its relative error."""
    card = scorecard(_statements()).set_index("variant")
    assert card.loc["A", "predictions"] == "1/2" and card.loc["A", "consistency"] == "2/2"
    assert card.loc["B", "predictions"] == "1/3" and card.loc["B", "consistency"] == "1/1"
    assert card.loc["B", "table4_1Nm_relative_error"] == pytest.approx(-0.022)
    assert headline(_statements()) == {"A": "predictions 1/2, consistency 2/2", "B": "predictions 1/3, consistency 1/1"}


def _table4(gamma):
    return pd.DataFrame({"torque_Nm": [3.0, 5.0, 8.0], "friction_torque_ratio": gamma,
                         "model_status": ["locked" if g >= 1 else "ok" for g in gamma]})


@pytest.mark.parametrize("criterion, kind", [("constant", CONSISTENCY), ("none", CONSISTENCY), ("speed", PREDICTION)])
def test_locking_statements_are_classed_by_slip_criterion(criterion, kind):
    """Under the constant criterion locking is the arithmetic γ = μT/0.48 ≥ 1 (a consistency
    check); without a criterion it fails by construction; Eq. 72 at every speed predicts it."""
    res = VariantResult("v", {}, slip_criterion=criterion, slip_threshold_Nm=0.48)
    got, why = _locking_kind(res, _table4([0.2 * t / 0.48 for t in (3.0, 5.0, 8.0)]), 0.2)
    assert got == kind
    if criterion == "constant":
        assert "arithmetic" in why and "exactly where" in why


def test_constant_criterion_locking_is_a_prediction_when_gamma_is_not_mu_T_over_threshold():
    """The arithmetic is checked, not assumed: a γ that is not μT/0.48, or locking that does not
    follow γ ≥ 1, makes the statement a prediction."""
    res = VariantResult("v", {}, slip_criterion="constant", slip_threshold_Nm=0.48)
    assert _locking_kind(res, _table4([1.3, 2.0, 3.0]), 0.2)[0] == PREDICTION
    odd = _table4([0.2 * t / 0.48 for t in (3.0, 5.0, 8.0)]).assign(model_status=["ok", "locked", "locked"])
    kind, why = _locking_kind(res, odd, 0.2)
    assert kind == PREDICTION and "not lock exactly where" in why
