"""Where a test plan starts from: a calibration posterior and its folder, or the priors.

A calibration study (``kind = "calibration"``) writes, beside each ``posterior_<run>.nc``, the files
a test plan needs and reads here: ``manifest.json`` (the rig's content hash after overrides),
``calibration.json`` (the priors and settings), ``diagnostics.csv`` (each run's amplitude law and
locking scatter), ``data.csv`` (the tests) and ``surrogate/`` (the threshold surrogate). Every
problem is a :class:`SchemaError` at the key that named the file, raised before anything is
written; a posterior of another rig (its manifest's hash, or the surrogate's first critical
speed, differs from this study's rig) is refused.
"""
from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from uqspline.studies.schema import SchemaError
from uqspline.uq.calibration import (PARAMETERS, CalibrationData, PriorError, PriorSpec,
                                     RigConstants, ThresholdSurrogate, load_posterior, priors_from_config,
                                     rig_constants)

__all__ = ["Sources", "read_alternative", "read_sources"]

#: Relative tolerance on the first critical speed of a surrogate against the study's rig.
_WN_TOLERANCE = 1e-6


@dataclass(frozen=True, eq=False)
class Sources:
    """The knowledge a test plan starts from, read and checked.

    Attributes
    ----------
    knowledge : ``posterior`` or ``prior``.
    posterior_path : the NetCDF (posterior knowledge), else None.
    idata : the posterior (ArviZ), else None.
    priors : the priors of the calibrated parameters (the calibration's, for a posterior).
    data : the calibration's tests (posterior knowledge), else None.
    surrogate : the calibration's threshold surrogate.
    surrogate_path : its folder.
    locking_sd_log : scatter of the slip threshold of the likelihood.
    run : the calibration run of the posterior (from its file name), else None.
    constants : the study rig's numbers (wn, slip threshold, SFD).
    notes : how the rig of each file was recognised, when not by its hash.
    """

    knowledge: str
    posterior_path: Path | None
    idata: Any
    priors: Mapping[str, PriorSpec]
    data: CalibrationData | None
    surrogate: ThresholdSurrogate
    surrogate_path: Path
    locking_sd_log: float
    run: str | None
    constants: RigConstants
    notes: tuple[str, ...] = ()


def _read_json(path: Path, key: str) -> dict:
    if not path.is_file():
        raise SchemaError(key, f"{path.parent} holds no {path.name}: not the output folder of a calibration study")
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise SchemaError(key, f"cannot read {path}: {exc}") from None


def _posterior(path: Path, key: str) -> Any:
    if not path.is_file():
        raise SchemaError(key, f"posterior file not found: {path}")
    try:
        idata = load_posterior(path)
        variables = set(idata["posterior"].data_vars)
    except Exception as exc:   # any reader failure is bad input here
        raise SchemaError(key, f"cannot read {path} as a posterior NetCDF: {exc}") from None
    missing = [v for v in PARAMETERS if v not in variables]
    if missing:
        raise SchemaError(key, f"{path.name} has no draws of {missing} (a calibration posterior holds "
                               f"{', '.join(PARAMETERS)})")
    return idata


def _fingerprint(folder: Path, idata: Any) -> tuple[float | None, float | None]:
    """What the calibration's files say of its rig's physics: the first critical speed (its
    surrogate, r/min) and the SFD's pure-oil damping (the posterior's residual damping over
    1 − β0, N·s/m)."""
    wn = None
    doc = folder / "surrogate" / "threshold_surrogate.json"
    if doc.is_file():
        wn = float(json.loads(doc.read_text()).get("first_critical_speed_rpm", float("nan")))
    c_pure = None
    post = idata["posterior"]
    if "sfd_damping_unsupplied_N_s_per_m" in post:
        ratio = (post["sfd_damping_unsupplied_N_s_per_m"].values / (1.0 - post["sfd_gas_fraction"].values)).ravel()
        c_pure = float(np.median(ratio))
    return wn, c_pure


def _close(a: float | None, b: float) -> bool:
    return a is not None and abs(a - b) <= _WN_TOLERANCE * abs(b)


def _check_rig(folder: Path, study: Any, key: str, idata: Any, constants: RigConstants) -> str | None:
    """The calibration's rig must be this study's rig after overrides: its manifest's content
    hash, or — when the hash differs (a manifest written by another uqspline version hashes the
    same file differently) — its physics: the first critical speed of its surrogate and the SFD's
    pure-oil damping of its posterior. Returns a note when the physics decided, else None."""
    manifest = _read_json(folder / "manifest.json", key)
    rig = manifest.get("rig", {})
    theirs, ours = rig.get("sha256_after_overrides"), study.rig.content_hash()
    if theirs == ours:
        return None
    wn, c_pure = _fingerprint(folder, idata)
    if rig.get("name") == study.rig.name and _close(wn, constants.first_critical_speed_rpm) and \
            _close(c_pure, constants.sfd_pure_oil_damping_N_s_per_m):
        return (f"{folder.name}: its manifest's rig hash ({str(theirs)[:12]}...) differs from this rig's ({ours[:12]}...), "
                f"but its first critical speed ({wn:.2f} r/min) and SFD pure-oil damping ({c_pure:.1f} N·s/m) are this "
                "rig's: the same rig, hashed by another uqspline version")
    raise SchemaError(key, f"{folder} is the calibration of rig {rig.get('name')!r} (content SHA-256 {str(theirs)[:12]}..."
                           f", first critical speed {wn if wn is None else round(wn, 2)} r/min, SFD pure-oil damping "
                           f"{c_pure if c_pure is None else round(c_pure, 1)} N·s/m); this study's rig "
                           f"{study.rig.name!r} has {ours[:12]}..., {constants.first_critical_speed_rpm:.2f} r/min, "
                           f"{constants.sfd_pure_oil_damping_N_s_per_m:.1f} N·s/m: a posterior of another rig cannot "
                           "plan tests on this one")


def _surrogate(folder: Path, constants: RigConstants, study: Any, key: str) -> ThresholdSurrogate:
    if not (folder / "threshold_surrogate.json").is_file():
        raise SchemaError(key, f"no calibration surrogate in {folder} (threshold_surrogate.json)")
    try:
        surrogate = ThresholdSurrogate.load(folder)
    except Exception as exc:
        raise SchemaError(key, f"cannot read the surrogate in {folder}: {exc}") from None
    wn = constants.first_critical_speed_rpm
    if abs(surrogate.first_critical_speed_rpm - wn) > _WN_TOLERANCE * wn:
        raise SchemaError(key, f"the surrogate in {folder} was fitted to a rig with first critical speed "
                               f"{surrogate.first_critical_speed_rpm:.2f} r/min; this study's rig has {wn:.2f} r/min")
    if surrogate.amplitude_law != constants.amplitude_law:
        raise SchemaError(key, f"the surrogate in {folder} is of amplitude_law {surrogate.amplitude_law!r}, this "
                               f"study's rig uses {constants.amplitude_law!r}")
    top = float(study.settings.speed_range_rpm[1])
    if top < surrogate.speed_limit_rpm:
        raise SchemaError("settings.speed_range_rpm", f"must reach the surrogate's speed limit "
                                                      f"{surrogate.speed_limit_rpm:g} r/min (the full-model runs "
                                                      f"search thresholds up to it), got {top:g}")
    return surrogate


def _run_row(folder: Path, run: str) -> Mapping[str, Any] | None:
    path = folder / "diagnostics.csv"
    if not path.is_file():
        return None
    frame = pd.read_csv(path)
    rows = frame[frame["run"] == run]
    return None if rows.empty else rows.iloc[0].to_dict()


def _calibration_priors(doc: Mapping[str, Any], run: str, key: str) -> dict[str, PriorSpec]:
    """The priors of the calibration run (widened for a ``*_wide_prior`` run)."""
    try:
        priors = priors_from_config(doc.get("priors"))
    except PriorError as exc:
        raise SchemaError(key, f"the calibration's priors: {exc}") from None
    if run.endswith("_wide_prior"):
        factor = float(doc.get("settings", {}).get("wider_prior_factor", 2.0))
        priors = {k: p.widened(factor) for k, p in priors.items()}
    return priors


def _posterior_sources(study: Any, table: Mapping[str, Any], constants: RigConstants) -> Sources:
    key = "test_plan.posterior"
    if table.get("posterior") is None:
        raise SchemaError(key, 'is missing (knowledge = "posterior" needs a calibration posterior NetCDF)')
    if study.tables.get("priors"):
        raise SchemaError("priors", "the priors of a posterior are its calibration's (calibration.json); "
                                    '[priors.NAME] applies with knowledge = "prior" only')
    path = (Path(study.path).parent / table["posterior"]).resolve()
    idata = _posterior(path, key)
    folder = path.parent
    note = _check_rig(folder, study, key, idata, constants)
    doc = _read_json(folder / "calibration.json", key)
    run = path.stem.removeprefix("posterior_")
    row = _run_row(folder, run)
    if row is not None and row.get("predictor") != "surrogate":
        raise SchemaError(key, f"{path.name} is the run {run!r} through the full model; a test plan starts from a "
                               "surrogate run (NUTS or SMC on the surrogate) of the same model form as its surrogate")
    locking = float(row["locking_sd_log"]) if row is not None else float(doc.get("settings", {}).get(
        "locking_sd_log", 0.05))
    sur_key = "test_plan.surrogate" if table.get("surrogate") else key
    sur_folder = (Path(study.path).parent / table["surrogate"]).resolve() if table.get("surrogate") else folder / "surrogate"
    surrogate = _surrogate(sur_folder, constants, study, sur_key)
    data_path = folder / "data.csv"
    if not data_path.is_file():
        raise SchemaError(key, f"{folder} holds no data.csv (the calibration's tests)")
    try:
        data = CalibrationData.from_experiments(pd.read_csv(data_path))
    except (ValueError, KeyError) as exc:
        raise SchemaError(key, f"cannot read the calibration's tests {data_path}: {exc}") from None
    return Sources("posterior", path, idata, _calibration_priors(doc, run, key), data, surrogate, sur_folder, locking,
                   run, constants, tuple(n for n in (note,) if n))


def _prior_sources(study: Any, table: Mapping[str, Any], constants: RigConstants) -> Sources:
    if table.get("posterior") is not None:
        raise SchemaError("test_plan.posterior", 'applies with knowledge = "posterior" only')
    if table.get("surrogate") is None:
        raise SchemaError("test_plan.surrogate", 'is missing (knowledge = "prior" needs the calibration surrogate '
                                                 'folder, e.g. reports/calibration/surrogate)')
    folder = (Path(study.path).parent / table["surrogate"]).resolve()
    surrogate = _surrogate(folder, constants, study, "test_plan.surrogate")
    raw = study.tables.get("priors") or {}
    try:
        priors = priors_from_config({k: dict(v) for k, v in raw.items()})
    except PriorError as exc:
        raise SchemaError(exc.path, exc.reason) from None
    return Sources("prior", None, None, priors, None, surrogate, folder, float(table["locking_sd_log"]), None,
                   constants)


def read_sources(study: Any, table: Mapping[str, Any]) -> Sources:
    """The knowledge of ``[test_plan]``, read and checked against the study's rig."""
    try:
        constants = rig_constants(study.rig)
    except ValueError as exc:
        raise SchemaError("study.rig", f"a test plan needs the calibration's rig numbers: {exc}") from None
    if table["knowledge"] == "posterior":
        return _posterior_sources(study, table, constants)
    return _prior_sources(study, table, constants)


def read_alternative(study: Any, table: Mapping[str, Any],
                     constants: RigConstants) -> tuple[str, Path, Any, str | None] | None:
    """``[test_plan.alternative]``: the other amplitude law, its posterior (same rig, the run of
    that law) and the note of its rig check, or None when not given."""
    alt = table.get("alternative") or {}
    law, given = alt.get("amplitude_law"), alt.get("posterior")
    if law is None and given is None:
        return None
    if law is None or given is None:
        raise SchemaError("test_plan.alternative", "needs both amplitude_law and posterior")
    try:
        study.rig.with_overrides({"model.amplitude_law": law})
    except Exception as exc:
        raise SchemaError("test_plan.alternative.amplitude_law", f"the rig refuses {law!r}: {exc}") from None
    if law == study.rig.data.get("model", {}).get("amplitude_law", "X0"):
        raise SchemaError("test_plan.alternative.amplitude_law", f"{law!r} is the rig's own law; name the other one")
    key = "test_plan.alternative.posterior"
    path = (Path(study.path).parent / given).resolve()
    idata = _posterior(path, key)
    note = _check_rig(path.parent, study, key, idata, constants)
    row = _run_row(path.parent, path.stem.removeprefix("posterior_"))
    if row is not None and row.get("amplitude_law") != law:
        raise SchemaError(key, f"{path.name} is a posterior of amplitude_law {row.get('amplitude_law')!r}, not {law!r}")
    return law, path, idata, note

