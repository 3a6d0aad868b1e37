"""Samplers of the calibration: NUTS on the surrogate, SMC on either model (batched for the full one).

:func:`run_nuts` is ``pm.sample``; :func:`run_smc` is ``pm.sample_smc`` with PyMC's IMH kernel,
or on the full model :func:`BatchedIMH`, the same kernel with the proposals of a step evaluated in
one batched forward call. Each returns a :class:`SamplerResult`.
"""
from __future__ import annotations

import time
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from uqspline.uq.calibration.likelihood import CalibrationModel

__all__ = ["BatchedIMH", "SamplerResult", "run_nuts", "run_smc"]


def _batched_imh_class():
    from pymc.blocking import DictToArrayBijection
    from pymc.model import modelcontext
    from pymc.pytensorf import compile as pm_compile
    from pymc.pytensorf import join_nonshared_inputs, make_shared_replacements
    from pymc.smc.kernels import IMH

    class _Prefetching:
        """Wraps IMH's proposal distribution: proposals are evaluated in one batch when drawn."""

        def __init__(self, dist, warm):
            self._dist, self._warm = dist, warm

        def rvs(self, *args, **kwargs):
            draws = self._dist.rvs(*args, **kwargs)
            self._warm(np.asarray(draws).reshape(len(draws), -1))
            return draws

        def logpdf(self, *args, **kwargs):
            return self._dist.logpdf(*args, **kwargs)

    class BatchedIMH(IMH):
        """PyMC's independent Metropolis–Hastings SMC kernel, with the forward model evaluated for
        all particles of a step in one batched call.

        PyMC calls the likelihood particle by particle; each call of the black-box Op would
        then be one forward call (a model build each). Here the initial population and every
        set of IMH proposals is sent to ``prefetch`` first; the Op then finds its results in the
        evaluator's cache. Sampling, tempering, resampling and acceptance are PyMC's.

        Extra keyword arguments: ``prefetch`` (callable on an (n, k) array of Op inputs) and
        ``op_inputs`` (the tensor of the model that the Op receives).
        """

        def __init__(self, *args, prefetch=None, op_inputs=None, **kwargs):
            super().__init__(*args, **kwargs)
            if prefetch is None or op_inputs is None:
                raise ValueError("BatchedIMH needs prefetch= and op_inputs=")
            model = modelcontext(kwargs.get("model"))
            point = model.initial_point()
            shared = make_shared_replacements(point, self.variables, model)
            # op_inputs is written in the random variables; the kernel's vectors hold the
            # (transformed) value variables.
            [op_values] = model.replace_rvs_by_values([op_inputs])
            [out], inarray = join_nonshared_inputs(point=point, outputs=[op_values], inputs=self.variables,
                                                   shared_inputs=shared)
            self._to_op_inputs = pm_compile([inarray], out, on_unused_input="ignore")
            self._prefetch = prefetch

        def _warm(self, vectors):
            self._prefetch(np.array([self._to_op_inputs(np.asarray(v, dtype="float64")) for v in vectors]))

        def initialize_population(self):
            population = super().initialize_population()
            vectors = [DictToArrayBijection.map({v.name: population[v.name][i] for v in self.variables}).data
                       for i in range(self.draws)]
            self._warm(vectors)
            return population

        def tune(self):
            super().tune()
            self.proposal_dist = _Prefetching(self.proposal_dist, self._warm)

    return BatchedIMH


def BatchedIMH(*args, **kwargs):
    """See the class built by :func:`_batched_imh_class` (factory: pymc is imported when used)."""
    return _batched_imh_class()(*args, **kwargs)


@dataclass(frozen=True, eq=False)
class SamplerResult:
    """One posterior: the InferenceData and how it was obtained."""

    label: str
    sampler: str            # "nuts" or "smc"
    predictor: str          # "surrogate" or "forward"
    amplitude_law: str
    idata: Any
    wall_s: float
    settings: Mapping[str, Any]
    counts: Mapping[str, Any] = field(default_factory=dict)
    calibration_model: CalibrationModel | None = None


def _compile_kwargs(mode: str | None) -> dict[str, Any]:
    """PyTensor compile mode: ``"auto"`` is NUMBA when numba is installed (compiles the PCE
    graph about twice as fast as the C backend here, and evaluates it faster), else the default."""
    import importlib.util

    if mode == "auto":
        mode = "NUMBA" if importlib.util.find_spec("numba") is not None else None
    return {"mode": mode} if mode else {}


def run_nuts(cm: CalibrationModel, *, draws=1000, tune=1000, chains=4, target_accept=0.95, seed=0,
             cores=1, progressbar=False, label="nuts", compile_mode: str | None = "auto",
             var_names: Sequence[str] | None = None) -> SamplerResult:
    """NUTS (``pm.sample``) on a surrogate model. ``var_names`` limits what the trace keeps
    (e.g. the parameters only: the deterministics then cost no second compilation)."""
    import pymc as pm

    if cm.predictor != "surrogate":
        raise ValueError("NUTS needs gradients: use the surrogate model (the forward Op is for SMC)")
    started = time.perf_counter()
    with cm.model, warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        idata = pm.sample(draws=int(draws), tune=int(tune), chains=int(chains), cores=int(cores),
                          target_accept=float(target_accept), random_seed=int(seed), progressbar=progressbar,
                          compute_convergence_checks=False, compile_kwargs=_compile_kwargs(compile_mode) or None,
                          var_names=None if var_names is None else list(var_names))
    settings = {"draws": draws, "tune": tune, "chains": chains, "target_accept": target_accept, "seed": seed}
    return SamplerResult(label, "nuts", "surrogate", cm.constants.amplitude_law, idata,
                         time.perf_counter() - started, settings, {}, cm)


def _stages_by_chain(values, chains: int) -> np.ndarray:
    """One SMC statistic as a float array (chain, stage), NaN-padded.

    PyMC stores a statistic of several chains as ``np.array(per_chain_lists, dtype=object)``:
    a (chains, stages) object array when every chain ran the same number of stages, but a
    (chains,) array of lists when they did not, which ArviZ then files as one chain of
    ``chains`` draws. Both layouts are read here, chain by chain."""
    vals = np.asarray(values, dtype=object)
    cells = list(vals.ravel())
    if len(cells) == chains and all(np.ndim(c) >= 1 for c in cells):     # ragged: one list per chain
        per_chain = [np.asarray(c, dtype=float).ravel() for c in cells]
    else:
        per_chain = [np.concatenate([np.atleast_1d(np.asarray(v, dtype=float)) for v in row])
                     for row in vals.reshape(chains, -1)]
    arr = np.full((chains, max(len(c) for c in per_chain)), np.nan)
    for i, c in enumerate(per_chain):
        arr[i, :len(c)] = c
    return arr


def _tidy_smc_stats(idata):
    """SMC's per-stage statistics come as object arrays (one list per chain, chains of unequal
    length), which NetCDF cannot store: rewrite them as float arrays (chain, stage), NaN-padded."""
    import xarray as xr

    stats = idata["sample_stats"]
    chains = idata["posterior"]["chain"].values
    new = {}
    for name, var in stats.data_vars.items():
        if var.dtype != object:
            new[name] = var
            continue
        new[name] = xr.DataArray(_stages_by_chain(var.values, len(chains)), dims=("chain", "stage"),
                                 coords={"chain": chains})
    tidy = xr.Dataset(new, attrs=dict(stats.attrs))
    if hasattr(idata, "groups") and callable(idata.groups):   # ArviZ 0.x InferenceData
        import arviz as az

        return az.InferenceData(**{g: idata[g] for g in idata.groups() if g != "sample_stats"}, sample_stats=tidy)
    idata["sample_stats"] = tidy                              # ArviZ 1.x DataTree
    return idata


def run_smc(cm: CalibrationModel, *, draws=1000, chains=2, threshold=0.5, correlation_threshold=0.01, seed=0,
            progressbar=False, label="smc", compile_mode: str | None = "auto") -> SamplerResult:
    """SMC (``pm.sample_smc``, IMH kernel; batched for the forward model) on either model."""
    import pymc as pm

    kwargs: dict[str, Any] = {"threshold": float(threshold), "correlation_threshold": float(correlation_threshold)}
    if cm.predictor == "forward":
        kwargs.update(kernel=_batched_imh_class(), prefetch=cm.evaluator.prefetch, op_inputs=cm.op_inputs)
    started = time.perf_counter()
    with cm.model, warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        warnings.filterwarnings("ignore", message=".*[Ss]ample.*")
        idata = pm.sample_smc(draws=int(draws), chains=int(chains), cores=1, random_seed=int(seed),
                              progressbar=progressbar, compute_convergence_checks=False,
                              compile_kwargs=_compile_kwargs(compile_mode if cm.predictor == "surrogate" else None),
                              **kwargs)
    idata = _tidy_smc_stats(idata)
    settings = {"draws": draws, "chains": chains, "threshold": threshold,
                "correlation_threshold": correlation_threshold, "seed": seed}
    counts = cm.evaluator.counts() if cm.evaluator is not None else {}
    return SamplerResult(label, "smc", cm.predictor, cm.constants.amplitude_law, idata,
                         time.perf_counter() - started, settings, counts, cm)
