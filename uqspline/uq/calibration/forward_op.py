"""The full forward model as a black box for SMC: batched, cached thresholds and a PyTensor Op.

:class:`ForwardThresholds` evaluates the threshold speeds at the test conditions for many
parameter points in one :func:`uqspline.forward` call (results cached, model runs counted);
:func:`ForwardThresholdOp` wraps it as a PyTensor Op without gradient.
"""
from __future__ import annotations

import functools
import time
from typing import Any

import numpy as np
import pandas as pd

from uqspline.forward import forward
from uqspline.rig import Rig
from uqspline.uq.calibration.constants import RigConstants, forward_samples
from uqspline.uq.calibration.data import CalibrationData

__all__ = ["ForwardThresholdOp", "ForwardThresholds"]


class ForwardThresholds:
    """Threshold speeds of the slipping rotor from the full forward model at the test
    conditions, for many parameter points at once; results are cached by parameter values and
    model runs are counted.

    ``theta`` rows are ``(mu, clearance_scale, sfd_gas_fraction)``. With analytic locking,
    (test, point) pairs at or above the slip threshold are not run: their slipping branch is
    the limit γ → 1 (X0 → 0, unbounded CL), a threshold at wn; whether the run is locked is
    decided in the likelihood (:func:`uqspline.uq.calibration.likelihood.build_model`). A rotor without a
    threshold below ``speed_limit_rpm`` gets ``speed_limit_rpm`` (a lower bound: the likelihood
    of a stable run is then 1 to within 1e-8 for any discrepancy the priors allow); a failed run
    gets :data:`FAILED_RPM` (zero likelihood: a model that fails explains nothing) and is counted.
    ``executor`` (optional, an executor of :mod:`uqspline.studies.executors`): each forward call
    is split into one chunk per worker; the results are the same as in this process.
    """

    FAILED_RPM = -1.0e6

    def __init__(self, rig: Rig, constants: RigConstants, data: CalibrationData, speed_limit_rpm: float = 9000.0,
                 executor=None):
        self.rig = rig
        self.executor = executor
        self.constants = constants
        self.data = data
        self.speed_limit_rpm = float(speed_limit_rpm)
        self.cache: dict[tuple, np.ndarray] = {}
        self.model_runs = 0
        self.forward_calls = 0
        self.failed_runs = 0
        self.wall_s = 0.0

    @staticmethod
    def _key(row) -> tuple:
        return tuple(float(f"{v:.12g}") for v in row)

    def prefetch(self, theta) -> None:
        """Evaluate every point of ``theta`` (n, 3) not in the cache, in one forward call."""
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        todo, seen = [], set()
        for row in theta:
            k = self._key(row)
            if k not in self.cache and k not in seen:
                seen.add(k)
                todo.append(row)
        if not todo:
            return
        todo = np.array(todo)
        d, c = self.data, self.constants
        pred = np.full((len(todo), d.n), self.speed_limit_rpm)
        point, test = np.meshgrid(np.arange(len(todo)), np.arange(d.n), indexing="ij")
        point, test = point.ravel(), test.ravel()
        if c.analytic_locking:
            slipping = todo[point, 0] * d.torque_Nm[test] < c.slip_threshold_Nm
            pred[point[~slipping], test[~slipping]] = c.first_critical_speed_rpm
            point, test = point[slipping], test[slipping]
        if point.size:
            samples = forward_samples(c, todo[point, 0], d.torque_Nm[test], todo[point, 1],
                                      d.sfd_supply_pressure_gauge_Pa[test], gas_fraction=todo[point, 2])
            started = time.perf_counter()
            out = self._forward(samples)
            self.wall_s += time.perf_counter() - started
            self.forward_calls += 1
            self.model_runs += int(point.size)
            th = np.where(out["censored"].to_numpy(), self.speed_limit_rpm, out["threshold_speed_rpm"].to_numpy())
            failed = out["status"].to_numpy() == "failed"
            self.failed_runs += int(failed.sum())
            pred[point, test] = np.where(failed, self.FAILED_RPM, np.minimum(th, self.speed_limit_rpm))
        for row, p in zip(todo, pred):
            self.cache[self._key(row)] = p

    def _forward(self, samples: pd.DataFrame) -> pd.DataFrame:
        """One forward call over ``samples``: in this process, or split into one chunk per worker
        of ``executor`` (rows do not depend on the rows beside them: the same results)."""
        model = functools.partial(forward, self.rig, speed_range_rpm=(self.constants.speed_range_rpm[0], self.speed_limit_rpm))
        workers = getattr(self.executor, "n_workers", 1) if self.executor is not None else 1
        if workers <= 1 or len(samples) < 2 * workers:
            return model(samples)
        bounds = np.linspace(0, len(samples), workers + 1).astype(int)
        chunks = [samples.iloc[a:b] for a, b in zip(bounds[:-1], bounds[1:])]
        parts = dict(self.executor.map_chunks(model, chunks))
        return pd.concat([parts[i] for i in range(len(chunks))])

    def __call__(self, theta) -> np.ndarray:
        """Thresholds (n, tests) for parameter points (n, 3)."""
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        self.prefetch(theta)
        return np.array([self.cache[self._key(row)] for row in theta])

    def counts(self) -> dict[str, Any]:
        return {"model_runs": self.model_runs, "forward_calls": self.forward_calls, "failed_runs": self.failed_runs,
                "distinct_points": len(self.cache), "forward_wall_s": self.wall_s}


def _op_class():
    from pytensor.graph.basic import Apply
    from pytensor.graph.op import Op
    import pytensor.tensor as pt

    class _ForwardThresholdOp(Op):
        """Black-box PyTensor Op: (mu, clearance_scale, sfd_gas_fraction) → thresholds per test
        (r/min) from :class:`ForwardThresholds`. No gradient: for SMC, not NUTS."""

        def __init__(self, evaluator: ForwardThresholds):
            self.evaluator = evaluator

        def make_node(self, theta):
            theta = pt.as_tensor_variable(theta).astype("float64")
            return Apply(self, [theta], [pt.dvector()])

        def perform(self, node, inputs, outputs):
            outputs[0][0] = np.asarray(self.evaluator(np.asarray(inputs[0])[None, :])[0], dtype="float64")

    return _ForwardThresholdOp


def ForwardThresholdOp(evaluator: ForwardThresholds):
    """The black-box Op over ``evaluator`` (a factory, so pytensor is imported only when used)."""
    return _op_class()(evaluator)
