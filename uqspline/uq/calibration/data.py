"""Test outcomes as calibration data: one observation per test condition.

A test of the rig is a run-up at a fixed transmitted torque and SFD supply pressure; its outcome
is either the threshold speed of instability (the speed where the instability signature first
appears) or "stable" up to the highest speed of the run. The calibration reads the outcome as a
threshold speed that is

* **observed** (``outcome == "threshold"``): the threshold enters the likelihood as a normal term,
  ``N(threshold | model threshold, sd)``;
* **right-censored** (``outcome == "stable"``): only "the threshold is above the highest tested
  speed" is known; it enters as ``P(threshold > max_tested_speed_rpm)``.

Every observation enters the likelihood once. A stable run that the model explains by locked
splines (μT above the slip threshold, §3.3) is still one censored observation: locking is the
model's explanation of it, not a second datum.

The table format is that of ``data/dai2023/experiments.csv`` (``uqspline.paper_data``), so a
user calibrates against their own rig's tests by writing a file with the same columns
(``docs/calibration.md``).
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd

from uqspline.paper_data import load_experiments

__all__ = ["CalibrationData", "load_calibration_data"]


@dataclass(frozen=True, eq=False)
class CalibrationData:
    """The observations of a calibration, one entry per test condition (arrays of length n).

    Attributes
    ----------
    test_id : tuple of str
    torque_Nm : ndarray
        Transmitted torque T of each test, N·m.
    sfd_supply_pressure_gauge_Pa : ndarray
        SFD oil supply pressure above ambient, Pa (0: unsupplied damper).
    observed : ndarray of bool
        True: a threshold was observed; False: stable up to ``max_tested_speed_rpm``.
    value_rpm : ndarray
        The observed threshold speed, r/min, or ``max_tested_speed_rpm`` for a stable test (the
        censoring point, as ``pm.Censored`` wants it).
    max_tested_speed_rpm : ndarray
        Highest speed of each run, r/min (the right-censoring point).
    measurement_sd_rpm : ndarray
        One standard deviation of an observed threshold, r/min.
    source : tuple of str
        Where each number comes from (table, section).
    """

    test_id: tuple[str, ...]
    torque_Nm: np.ndarray
    sfd_supply_pressure_gauge_Pa: np.ndarray
    observed: np.ndarray
    value_rpm: np.ndarray
    max_tested_speed_rpm: np.ndarray
    measurement_sd_rpm: np.ndarray
    source: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        n = len(self.test_id)
        if n == 0:
            raise ValueError("calibration data need at least one test, got none")
        for name in ("torque_Nm", "sfd_supply_pressure_gauge_Pa", "observed", "value_rpm",
                     "max_tested_speed_rpm", "measurement_sd_rpm"):
            value = np.asarray(getattr(self, name), dtype=bool if name == "observed" else float)
            if value.shape != (n,):
                raise ValueError(f"{name} must have one value per test ({n}), got shape {value.shape}")
            if name != "observed" and not np.all(np.isfinite(value)):
                raise ValueError(f"{name} must be finite, got {value.tolist()}")
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        if not self.source:
            object.__setattr__(self, "source", ("",) * n)
        for name, lo in (("torque_Nm", 0.0), ("measurement_sd_rpm", 0.0), ("max_tested_speed_rpm", 0.0)):
            bad = getattr(self, name) <= lo
            if bad.any():
                raise ValueError(f"{name} must be > {lo}, got {getattr(self, name)[bad].tolist()} "
                                 f"(tests {[t for t, b in zip(self.test_id, bad) if b]})")
        if np.any(self.sfd_supply_pressure_gauge_Pa < 0):
            raise ValueError(f"sfd_supply_pressure_gauge_Pa must be >= 0, got {self.sfd_supply_pressure_gauge_Pa.tolist()}")
        above = self.observed & (self.value_rpm > self.max_tested_speed_rpm)
        if above.any():
            raise ValueError(f"an observed threshold must be <= max_tested_speed_rpm; tests "
                             f"{[t for t, b in zip(self.test_id, above) if b]} are above it")
        stable_values = self.value_rpm[~self.observed]
        if not np.allclose(stable_values, self.max_tested_speed_rpm[~self.observed]):
            raise ValueError("value_rpm of a stable test must equal its max_tested_speed_rpm (the censoring point)")

    @property
    def n(self) -> int:
        """Number of tests (= number of likelihood terms)."""
        return len(self.test_id)

    @classmethod
    def from_experiments(cls, experiments: pd.DataFrame, series: Sequence[str] | None = None) -> "CalibrationData":
        """From a table in the format of ``uqspline.paper_data.load_experiments``.

        Parameters
        ----------
        experiments : DataFrame with columns ``test_id, torque_Nm, sfd_supply_pressure_gauge_Pa,
            outcome, threshold_speed_rpm, max_tested_speed_rpm, measurement_sd_rpm`` (and
            optionally ``series``, ``source``).
        series : keep only these values of the ``series`` column (all rows when None).
        """
        frame = experiments
        if series is not None:
            series = [series] if isinstance(series, str) else list(series)
            if "series" not in frame.columns:
                raise ValueError("series selection given but the table has no 'series' column")
            unknown = sorted(set(series) - set(frame["series"]))
            if unknown:
                raise ValueError(f"series {unknown} not in the table (has {sorted(set(frame['series']))})")
            frame = frame[frame["series"].isin(series)]
        outcome = frame["outcome"].astype(str).to_numpy()
        bad = sorted(set(outcome) - {"threshold", "stable"})
        if bad:
            raise ValueError(f"outcome must be 'threshold' or 'stable', got {bad}")
        observed = outcome == "threshold"
        max_speed = frame["max_tested_speed_rpm"].to_numpy(dtype=float)
        value = np.where(observed, frame["threshold_speed_rpm"].to_numpy(dtype=float), max_speed)
        return cls(
            test_id=tuple(frame["test_id"].astype(str)),
            torque_Nm=frame["torque_Nm"].to_numpy(dtype=float),
            sfd_supply_pressure_gauge_Pa=frame["sfd_supply_pressure_gauge_Pa"].to_numpy(dtype=float),
            observed=observed,
            value_rpm=value,
            max_tested_speed_rpm=max_speed,
            measurement_sd_rpm=frame["measurement_sd_rpm"].to_numpy(dtype=float),
            source=tuple(frame["source"].astype(str)) if "source" in frame.columns else (),
        )

    def with_outcomes(self, observed, value_rpm) -> "CalibrationData":
        """The same test conditions with other outcomes (e.g. simulated ones)."""
        observed = np.asarray(observed, dtype=bool)
        value = np.where(observed, np.asarray(value_rpm, dtype=float), self.max_tested_speed_rpm)
        return replace(self, observed=observed, value_rpm=value)

    def to_frame(self) -> pd.DataFrame:
        """One row per test: the conditions, the outcome and the likelihood term it gives."""
        return pd.DataFrame({
            "test_id": list(self.test_id),
            "torque_Nm": self.torque_Nm,
            "sfd_supply_pressure_gauge_Pa": self.sfd_supply_pressure_gauge_Pa,
            "outcome": np.where(self.observed, "threshold", "stable"),
            "threshold_speed_rpm": np.where(self.observed, self.value_rpm, np.nan),
            "max_tested_speed_rpm": self.max_tested_speed_rpm,
            "measurement_sd_rpm": self.measurement_sd_rpm,
            "likelihood_term": np.where(self.observed, "normal", "right-censored"),
            "source": list(self.source),
        })


def load_calibration_data(path: str | Path | None = None, series: Sequence[str] | None = None) -> CalibrationData:
    """Read a tests table (default: the paper's Table 4, ``data/dai2023/experiments.csv``)."""
    return CalibrationData.from_experiments(load_experiments(path), series)
