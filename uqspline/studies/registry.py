"""The registry of study kinds: each kind's schema (its own tables) and its runner, in one place.

A kind lives in one module under :mod:`uqspline.studies.kinds` with the same shape:

* ``run(run: StudyRun) -> mapping | None`` — the runner (the mapping goes into ``manifest.json``
  as ``kind_details``; its ``"summary"`` is the line printed at the end);
* ``validate(study) -> None`` (optional) — the cross-field rules of its tables that need the rig
  or other tables, raising :class:`~uqspline.studies.schema.SchemaError` (or ``ValueError``);
* ``plan(study) -> Design`` (optional) — the evaluations it will make (``uqspline status``);
* ``status_blocks(study)`` (optional) — its blocks for ``uqspline status`` before they run, a
  list of ``(name, samples)`` (a sample table, counted against the store) or ``(name, counts)``
  (a mapping with ``planned`` and, for blocks outside the store, ``done``, ``failed``, ``unit``).
  Blocks a run records in the store (``StudyRun.evaluate(..., block=...)``) are counted too.

Its tables are declared in :mod:`uqspline.studies.schema` (``schema/<kind>.py``, ``TABLES``) and
read by the study loader before ``validate`` is called. The kind module is imported only when a
study of that kind is loaded, so importing the runner stays cheap and a broken kind fails alone.

Add a kind: a module in ``kinds/``, its tables in ``schema/``, one :class:`StudyKind` line here
(or ``run_study(..., kinds=with_kind(KINDS, StudyKind(...)))`` from a script).
"""
from __future__ import annotations

import importlib
import types
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from uqspline.studies.schema import Table
from uqspline.studies.schema import calibration as calibration_schema
from uqspline.studies.schema import paper_figures as paper_figures_schema
from uqspline.studies.schema import risk as risk_schema
from uqspline.studies.schema import sensitivity as sensitivity_schema
from uqspline.studies.schema import test_plan as test_plan_schema

if TYPE_CHECKING:
    from uqspline.studies.runner import StudyRun
    from uqspline.studies.spec import Study
    from uqspline.uq.designs import Design

__all__ = ["KINDS", "StudyKind", "with_kind"]


@dataclass(frozen=True)
class StudyKind:
    """One kind of study.

    Attributes
    ----------
    name : str
    handler : callable
        ``handler(run: StudyRun) -> mapping | None`` (see the module docstring).
    module : str, optional
        Module the handler needs; checked with :func:`importlib.util.find_spec` before anything
        is written.
    tables : tuple of str
        The kind's own top-level tables (``[sensitivity]``, ...), read into ``Study.tables``.
    schema : mapping of str to Table
        The schema of those tables; a listed table without one is passed on as read.
    needs_samples : bool
        The study must give ``[inputs.*]``, ``[[test_points]]`` or ``[test_matrix]``.
    plan : callable, optional
        ``plan(study) -> Design``: the evaluations the kind will make.
    validate : callable, optional
        ``validate(study)``: the kind's cross-field rules.
    status_blocks : callable, optional
        ``status_blocks(study)``: its blocks before they run (see the module docstring).
    reports : bool
        ``uqspline report`` applies to the kind.
    """

    name: str
    handler: Callable[["StudyRun"], Mapping[str, Any] | None]
    module: str | None = None
    tables: tuple[str, ...] = ()
    schema: Mapping[str, Table] = field(default_factory=dict)
    needs_samples: bool = False
    plan: Callable[["Study"], "Design"] | None = None
    validate: Callable[["Study"], None] | None = None
    status_blocks: Callable[["Study"], list] | None = None
    reports: bool = False
    description: str = ""


def _lazy(module: str, attr: str) -> Callable[..., Any]:
    """A function that imports ``module`` only when called."""
    def call(*args, **kwargs):
        return getattr(importlib.import_module(module), attr)(*args, **kwargs)

    call.__name__ = call.__qualname__ = f"{module}.{attr}"
    return call


def _kind(name: str, module: str, *, schema: Mapping[str, Table] | None = None, tables: tuple[str, ...] = (),
          validate: bool = True, plan: bool = False, status: bool = False, **options: Any) -> StudyKind:
    path = f"uqspline.studies.kinds.{module}"
    schema = dict(schema or {})
    return StudyKind(name, _lazy(path, "run"), module=path, tables=tables or tuple(schema),
                     schema={t: schema[t] for t in (tables or schema) if t in schema},
                     validate=_lazy(path, "validate") if validate else None,
                     plan=_lazy(path, "plan") if plan else None,
                     status_blocks=_lazy(path, "status_blocks") if status else None, **options)


#: The registry of study kinds.
KINDS: Mapping[str, StudyKind] = types.MappingProxyType({
    "sweep": _kind("sweep", "sweep", validate=False, plan=True, needs_samples=True,
                   description="design of experiments: inputs and/or test matrix through the forward model"),
    "paper_figures": _kind("paper_figures", "paper_figures", schema=paper_figures_schema.TABLES,
                           reports=True, description="the paper's figures and tables on the rig"),
    "sensitivity": _kind("sensitivity", "sensitivity", schema=sensitivity_schema.TABLES,
                         tables=("sensitivity", "surrogate"), needs_samples=True, reports=True, status=True,
                         description="Sobol' (with convergence), Morris, PAWN, polynomial chaos"),
    "surrogate": _kind("surrogate", "sensitivity", schema=sensitivity_schema.TABLES, tables=("surrogate",),
                       needs_samples=True, reports=True, status=True,
                       description="validated polynomial chaos surrogates and status probabilities"),
    "calibration": _kind("calibration", "calibration", schema=calibration_schema.TABLES, reports=True, status=True,
                         description="Bayesian calibration (PyMC, ArviZ) against test thresholds"),
    "risk": _kind("risk", "risk", schema=risk_schema.TABLES, needs_samples=True, reports=True, status=True,
                  description="probabilistic instability-risk report"),
    "test_plan": _kind("test_plan", "test_plan", schema=test_plan_schema.TABLES, reports=True,
                       description="the next physical test, ranked by expected information gain"),
})


def with_kind(kinds: Mapping[str, StudyKind], kind: StudyKind) -> Mapping[str, StudyKind]:
    """A new registry with ``kind`` added (or replacing the entry of the same name)."""
    return types.MappingProxyType({**kinds, kind.name: kind})
