"""Rigs as TOML files: parsing, validation and overrides (documented in ``docs/rig_format.md``).

A rig file is read into a plain nested dict (``Rig.data``), validated completely (every unknown
key, wrong type, NaN or out-of-range value is refused with the dotted path of the field and its
value), and converted into frozen physics objects by :mod:`uqspline.physics.model`. Overrides address
either a short name (``mu``, ``torque_Nm``, ``clearance_m`` — every coupling —,
``sfd_gas_fraction``, ``sfd_supply_pressure_Pa``, ``sfd_damping_N_s_per_m``) or a dotted path
into the file (``couplings.turbine_end.clearance_m``, ``bearings.b1.stiffness_N_per_m``).
"""
from __future__ import annotations

import copy
import hashlib
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from uqspline.util.errors import InputError
from uqspline.physics.spline import AMPLITUDE_LAWS, DAMPING_LAWS, LOCKED_COUPLINGS, MU_RANGE, OMEGA_REFERENCES, OMEGA_UNITS, SLIP_CRITERIA


class RigError(InputError):
    """A rig file or an override is invalid; the message names the field and the value."""


NUM = (int, float)
#: How the rotor's equations are written: "auto" (complex coordinates unless a support needs the
#: real ones), "real" (always real coordinates: x, y and the two tilts per node).
FORMULATIONS = ("auto", "real")
#: A support coefficient: a number, or a list over ``speed_rpm`` (checked by ``_validate_bearing``).
SUPPORT_VALUE = (int, float, list)
#: Isotropic keys, then the eight coefficients of F = −K[x, y]ᵀ − C[x', y']ᵀ (physics.supports).
ISOTROPIC_SUPPORT_KEYS = ("stiffness_N_per_m", "damping_N_s_per_m")
DIRECTIONAL_SUPPORT_KEYS = ("kxx_N_per_m", "kxy_N_per_m", "kyx_N_per_m", "kyy_N_per_m",
                            "cxx_N_s_per_m", "cxy_N_s_per_m", "cyx_N_s_per_m", "cyy_N_s_per_m")
SUPPORT_KEYS = ISOTROPIC_SUPPORT_KEYS + DIRECTIONAL_SUPPORT_KEYS

# Schema: for each table, the allowed keys with (type, required, check). Checks: "pos" (> 0),
# "nonneg" (>= 0), "mu" (in MU_RANGE), "frac" (in (0, 1]), "int3" (integer >= 3), a tuple of
# allowed strings, or None.
_NODE_REF = {"shaft": (str, True, None), "at_m": (NUM, True, "nonneg")}
SCHEMA: dict[str, dict[str, tuple]] = {
    "rig": {"name": (str, True, None), "description": (str, False, None), "source": (str, False, None),
            "plausibility_checks": (bool, False, None)},
    "model": {
        "damping_law": (str, False, DAMPING_LAWS),
        "amplitude_law": (str, False, AMPLITUDE_LAWS),
        "slip_criterion": (str, False, SLIP_CRITERIA),
        "omega_reference": (str, False, OMEGA_REFERENCES),
        "omega_unit": (str, False, OMEGA_UNITS),
        "locked_coupling": (str, False, LOCKED_COUPLINGS),
        "omega_floor_rad_s": (NUM, False, "pos"),
        "gamma_max": (NUM, False, "gamma"),
        "reduced_modes": (int, False, "posint"),
        "formulation": (str, False, FORMULATIONS),
        "reduction_tolerance": (NUM, False, "pos"),
    },
    "operating": {
        "friction_coefficient": (NUM, True, "mu"),
        "torque_Nm": (NUM, True, "nonneg"),
        "speed_range_rpm": (list, True, "range"),
        "max_operating_speed_rpm": (NUM, False, "pos"),
        "scan_step_rpm": (NUM, False, "pos"),
        "sfd_supply_pressure_gauge_Pa": (NUM, False, "nonneg"),
        "threshold_tolerance_rpm": (NUM, False, "pos"),
    },
    "material": {
        "youngs_modulus_Pa": (NUM, True, "pos"),
        "poisson_ratio": (NUM, True, "poisson"),
        "density_kg_per_m3": (NUM, True, "pos"),
        "internal_damping_s": (NUM, False, "nonneg"),
        "loss_factor": (NUM, False, "nonneg"),
    },
    "shaft": {"material": (str, True, None), "start_m": (NUM, True, None), "sections": (list, True, None),
              "description": (str, False, None)},
    "section": {"length_m": (NUM, True, "pos"), "outer_diameter_m": (NUM, True, "pos"),
                "inner_diameter_m": (NUM, False, "nonneg"), "elements": (int, False, "posint"),
                "internal_damping_s": (NUM, False, "nonneg"), "loss_factor": (NUM, False, "nonneg")},
    "disk": {**_NODE_REF, "mass_kg": (NUM, False, "nonneg"), "diametral_inertia_kg_m2": (NUM, False, "nonneg"),
             "polar_inertia_kg_m2": (NUM, False, "nonneg"), "outer_diameter_m": (NUM, False, "pos"),
             "inner_diameter_m": (NUM, False, "nonneg"), "width_m": (NUM, False, "pos"), "material": (str, False, None),
             "description": (str, False, None)},
    "bearing": {**_NODE_REF, **{k: (SUPPORT_VALUE, False, None) for k in SUPPORT_KEYS},
                "speed_rpm": (list, False, None),
                "angular_stiffness_N_m_per_rad": (NUM, False, "nonneg"), "description": (str, False, None)},
    "sfd": {**_NODE_REF, "damping_N_s_per_m": (NUM, False, "nonneg"), "journal_radius_m": (NUM, False, "pos"),
            "land_length_m": (NUM, False, "pos"), "radial_clearance_m": (NUM, False, "pos"),
            "film": (str, False, ("pi", "2pi", "auto")), "viscosity_Pa_s": (NUM, False, "pos"),
            "orbit_eccentricity_ratio": (NUM, False, "ecc"), "dynamic_pressure_orbit_ratio": (NUM, False, "ecc"),
            "reference_gas_fraction": (NUM, False, "frac01"), "reference_pressure_Pa": (NUM, False, "pos"),
            "vapour_pressure_Pa": (NUM, False, "nonneg"), "ambient_pressure_Pa": (NUM, False, "pos"),
            "description": (str, False, None)},
    "cross_coupling": {**_NODE_REF, "q_N_per_m": (NUM, True, None), "description": (str, False, None)},
    "unbalance": {**_NODE_REF, "amount_kg_m": (NUM, True, "nonneg"), "phase_deg": (NUM, False, None)},
    "spline_part": {"mass_kg": (NUM, True, "pos"), "diametral_inertia_kg_m2": (NUM, True, "nonneg"),
                    "polar_inertia_kg_m2": (NUM, True, "nonneg")},
    "coupling": {
        "external": (dict, True, "node"), "internal": (dict, True, "node"),
        "external_spline": (dict, True, "spline_part"), "internal_spline": (dict, True, "spline_part"),
        "lateral_stiffness_N_per_m": (NUM, False, "pos"), "angular_stiffness_N_m_per_rad": (NUM, False, "pos"),
        "tooth": (dict, False, "tooth"),
        "teeth": (int, True, "int3"), "pitch_radius_m": (NUM, True, "pos"), "pressure_angle_deg": (NUM, True, "angle"),
        "face_width_m": (NUM, True, "pos"), "axial_length_m": (NUM, True, "pos"), "clearance_m": (NUM, True, "nonneg"),
        "relative_eccentricity_m": (NUM, False, "nonneg"), "slip_threshold_Nm": (NUM, False, "pos"),
        "lateral_damping_times_omega_N_per_m": (NUM, False, "pos"),
        "angular_damping_times_omega_N_m_per_rad": (NUM, False, "pos"),
        "reference_friction_torque_Nm": (NUM, False, "pos"),
        "viscous_lateral_damping_N_s_per_m": (NUM, False, "nonneg"),
        "viscous_angular_damping_N_m_s_per_rad": (NUM, False, "nonneg"),
        "damping_law": (str, False, DAMPING_LAWS),
        "description": (str, False, None),
    },
    "tooth": {"module_m": (NUM, True, "pos"), "addendum_coeff": (NUM, False, "pos"), "dedendum_coeff": (NUM, False, "pos"),
              "youngs_modulus_Pa": (NUM, False, "pos"), "poisson_ratio": (NUM, False, "poisson"),
              "internal_rim_radius_m": (NUM, False, "pos"), "plane": (str, False, ("strain", "stress"))},
}
TOP_LEVEL = {"rig": "rig", "model": "model", "operating": "operating", "materials": "material*", "shafts": "shaft*",
             "disks": "disk*", "bearings": "bearing*", "sfd": "sfd", "couplings": "coupling*",
             "cross_couplings": "cross_coupling*", "unbalance": "unbalance*", "assumptions": "free", "sources": "free",
             "verification": "free"}
REQUIRED_TOP = ("rig", "operating", "materials", "shafts", "bearings")

SHORT_NAMES: dict[str, str] = {
    "mu": "operating.friction_coefficient",
    "torque_Nm": "operating.torque_Nm",
    "sfd_supply_pressure_Pa": "operating.sfd_supply_pressure_gauge_Pa",
    "sfd_gas_fraction": "sfd.reference_gas_fraction",
    "sfd_damping_N_s_per_m": "sfd.damping_N_s_per_m",
    "clearance_m": "couplings.*.clearance_m",
}


def _check_value(path: str, value: Any, kind: type | tuple, check) -> None:
    if kind is NUM or kind == NUM:
        if isinstance(value, bool) or not isinstance(value, NUM):
            raise RigError(f"{path} must be a number, got {value!r}")
        if not math.isfinite(value):
            raise RigError(f"{path} must be finite, got {value!r}")
    elif kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise RigError(f"{path} must be an integer, got {value!r}")
    elif not isinstance(value, kind):
        raise RigError(f"{path} must be a {getattr(kind, '__name__', kind)}, got {value!r}")
    if check is None or isinstance(check, str) and check in ("node", "spline_part", "tooth"):
        return
    if isinstance(check, tuple):
        if value not in check:
            raise RigError(f"{path} must be one of {', '.join(map(repr, check))}, got {value!r}")
        return
    bad = {
        "pos": lambda v: v <= 0,
        "nonneg": lambda v: v < 0,
        "mu": lambda v: not (MU_RANGE[0] <= v <= MU_RANGE[1]),
        "frac01": lambda v: not (0 <= v <= 1),
        "gamma": lambda v: not (0 < v < 1),
        "posint": lambda v: v < 1,
        "int3": lambda v: v < 3,
        "angle": lambda v: not (0 < v < 90),
        "poisson": lambda v: not (-1 < v < 0.5),
        "ecc": lambda v: not (0 <= v < 1),
        "range": lambda v: False,
    }[check]
    if bad(value):
        what = {"pos": "> 0", "nonneg": ">= 0", "mu": f"in [{MU_RANGE[0]}, {MU_RANGE[1]}]", "frac01": "in [0, 1]",
                "gamma": "in (0, 1)", "posint": ">= 1", "int3": ">= 3 (Eq. 15 needs three teeth)",
                "angle": "in (0, 90) deg", "poisson": "in (-1, 0.5)", "ecc": "in [0, 1)"}[check]
        raise RigError(f"{path} must be {what}, got {value!r}")
    if check == "range":
        if len(value) != 2 or not all(isinstance(v, NUM) and not isinstance(v, bool) and math.isfinite(v) for v in value):
            raise RigError(f"{path} must be [low, high] in r/min, got {value!r}")
        if not (0 <= value[0] < value[1]):
            raise RigError(f"{path} must satisfy 0 <= low < high (a non-empty speed range), got {value!r}")


def _validate_table(path: str, table: Any, schema_name: str) -> None:
    schema = SCHEMA[schema_name]
    if not isinstance(table, dict):
        raise RigError(f"{path} must be a table, got {table!r}")
    for key in table:
        if key not in schema:
            raise RigError(f"{path}.{key} is not a known field (known: {', '.join(sorted(schema))})")
    for key, (kind, required, check) in schema.items():
        if key not in table:
            if required:
                raise RigError(f"{path}.{key} is missing")
            continue
        value = table[key]
        _check_value(f"{path}.{key}", value, kind, check)
        if check == "node":
            _validate_table(f"{path}.{key}", value, "node_ref")
        elif check in ("spline_part", "tooth"):
            _validate_table(f"{path}.{key}", value, check)


SCHEMA["node_ref"] = dict(_NODE_REF)

# Plausible magnitudes of real machines, far outside any rotor this model is for but inside what
# floating point can carry through an eigenvalue problem: a value beyond them is a typo or a unit
# slip (mm for m, r/min for rad/s, bar for Pa), refused with the bound and its reason. A rig that
# really needs one sets [rig] plausibility_checks = false (recorded in its content hash).
PLAUSIBLE: dict[tuple[str, str], tuple[float, float, str]] = {
    ("material", "youngs_modulus_Pa"): (1e6, 1.5e12, "from soft polymers to diamond"),
    ("material", "density_kg_per_m3"): (10.0, 2.5e4, "from foams to osmium"),
    ("material", "internal_damping_s"): (0.0, 1e-2, "Kelvin-Voigt retardation times of metals and composites (1e-6 to 1e-3 s)"),
    ("material", "loss_factor"): (0.0, 0.5, "material loss factors (steel 1e-4 to 1e-3, composites up to 0.05)"),
    ("section", "internal_damping_s"): (0.0, 1e-2, "Kelvin-Voigt retardation times of metals and composites (1e-6 to 1e-3 s)"),
    ("section", "loss_factor"): (0.0, 0.5, "material loss factors (steel 1e-4 to 1e-3, composites up to 0.05)"),
    ("section", "length_m"): (0.0, 100.0, "a rotor section"),
    ("section", "outer_diameter_m"): (0.0, 10.0, "a rotor shaft"),
    ("disk", "mass_kg"): (0.0, 1e6, "a rotor disk"),
    ("disk", "outer_diameter_m"): (0.0, 20.0, "a rotor disk"),
    ("bearing", "stiffness_N_per_m"): (0.0, 1e12, "bearings and supports"),
    ("bearing", "damping_N_s_per_m"): (0.0, 1e9, "bearings and supports"),
    ("bearing", "kxx_N_per_m"): (0.0, 1e12, "bearings and supports"),
    ("bearing", "kyy_N_per_m"): (0.0, 1e12, "bearings and supports"),
    ("bearing", "kxy_N_per_m"): (-1e12, 1e12, "bearings and supports"),
    ("bearing", "kyx_N_per_m"): (-1e12, 1e12, "bearings and supports"),
    ("bearing", "cxx_N_s_per_m"): (0.0, 1e9, "bearings and supports"),
    ("bearing", "cyy_N_s_per_m"): (0.0, 1e9, "bearings and supports"),
    ("bearing", "cxy_N_s_per_m"): (-1e9, 1e9, "bearings and supports"),
    ("bearing", "cyx_N_s_per_m"): (-1e9, 1e9, "bearings and supports"),
    ("bearing", "angular_stiffness_N_m_per_rad"): (0.0, 1e12, "bearings and supports"),
    ("sfd", "damping_N_s_per_m"): (0.0, 1e9, "squeeze film dampers"),
    ("sfd", "journal_radius_m"): (0.0, 5.0, "squeeze film dampers"),
    ("sfd", "land_length_m"): (0.0, 5.0, "squeeze film dampers"),
    ("sfd", "radial_clearance_m"): (0.0, 0.01, "squeeze film clearances (tens to hundreds of µm)"),
    ("sfd", "viscosity_Pa_s"): (0.0, 10.0, "lubricating oils (about 0.001 to 1 Pa s)"),
    ("sfd", "reference_pressure_Pa"): (0.0, 1e8, "oil supply pressures (up to 1000 bar)"),
    ("sfd", "ambient_pressure_Pa"): (0.0, 1e7, "ambient pressures"),
    ("sfd", "vapour_pressure_Pa"): (0.0, 1e7, "vapour pressures of oils and fuels"),
    ("operating", "torque_Nm"): (0.0, 1e7, "shaft torques"),
    ("operating", "sfd_supply_pressure_gauge_Pa"): (0.0, 1e8, "oil supply pressures (up to 1000 bar)"),
    ("operating", "max_operating_speed_rpm"): (0.0, 1e6, "rotor speeds (up to 10^6 r/min)"),
    ("operating", "scan_step_rpm"): (0.0, 1e6, "rotor speeds (up to 10^6 r/min)"),
    ("coupling", "lateral_stiffness_N_per_m"): (0.0, 1e12, "spline couplings"),
    ("coupling", "angular_stiffness_N_m_per_rad"): (0.0, 1e12, "spline couplings"),
    ("coupling", "teeth"): (3, 1000, "spline couplings"),
    ("coupling", "pitch_radius_m"): (0.0, 5.0, "spline couplings"),
    ("coupling", "face_width_m"): (0.0, 2.0, "spline couplings"),
    ("coupling", "axial_length_m"): (0.0, 5.0, "spline couplings"),
    ("coupling", "clearance_m"): (0.0, 0.01, "spline clearances (µm to a few mm)"),
    ("coupling", "relative_eccentricity_m"): (0.0, 0.1, "spline misalignments"),
    ("coupling", "slip_threshold_Nm"): (0.0, 1e7, "shaft torques"),
    ("coupling", "viscous_lateral_damping_N_s_per_m"): (0.0, 1e9, "damping of couplings"),
    ("coupling", "viscous_angular_damping_N_m_s_per_rad"): (0.0, 1e9, "damping of couplings"),
    ("cross_coupling", "q_N_per_m"): (-1e12, 1e12, "cross-coupled stiffnesses"),
    ("unbalance", "amount_kg_m"): (0.0, 1e3, "rotor unbalances"),
    ("tooth", "module_m"): (0.0, 0.1, "spline modules (up to 100 mm)"),
    ("tooth", "youngs_modulus_Pa"): (1e6, 1.5e12, "from soft polymers to diamond"),
}
#: Highest speed of an analysed range, r/min.
PLAUSIBLE_SPEED_RPM = 1e6


def _check_plausible(path: str, schema_name: str, key: str, value: Any) -> None:
    bound = PLAUSIBLE.get((schema_name, key))
    if bound is None or isinstance(value, bool) or not isinstance(value, NUM):
        return
    low, high, what = bound
    if not low <= value <= high:
        raise RigError(f"{path} = {value!r} is outside the plausible range [{low:g}, {high:g}] ({what}); a unit "
                       "slip? (a rig that needs it sets [rig] plausibility_checks = false)")


def check_plausible(data: Mapping[str, Any]) -> None:
    """Every magnitude of a rig dict inside :data:`PLAUSIBLE` (unless ``[rig] plausibility_checks``
    is false); raise :class:`RigError` naming the field, the value and the bound."""
    if data.get("rig", {}).get("plausibility_checks", True) is False:
        return
    for path, schema_name, key, value in _numbers(data):
        _check_plausible(path, schema_name, key, value)
    hi = data["operating"]["speed_range_rpm"][1]
    if hi > PLAUSIBLE_SPEED_RPM:
        raise RigError(f"operating.speed_range_rpm = {data['operating']['speed_range_rpm']!r} reaches beyond the "
                       f"plausible {PLAUSIBLE_SPEED_RPM:g} r/min of rotor speeds; a unit slip? (a rig that needs it "
                       "sets [rig] plausibility_checks = false)")


_GROUPS = {"couplings": "coupling", "bearings": "bearing", "disks": "disk", "cross_couplings": "cross_coupling",
           "materials": "material", "unbalance": "unbalance"}


def check_field(data: Mapping[str, Any], path: str, value: Any) -> None:
    """``value`` for the field at dotted ``path`` of a rig, checked as the rig file would check it
    (type, range, plausible magnitude): for values applied without building a new rig, such as
    the per-sample operating point of :func:`uqspline.forward.forward`. Unknown paths pass."""
    parts = path.split(".")
    if len(parts) == 2 and parts[0] in ("operating", "sfd", "model"):
        schema_name, key = parts
    elif len(parts) == 3 and parts[0] in _GROUPS:
        schema_name, key = _GROUPS[parts[0]], parts[2]
    else:
        return
    spec = SCHEMA[schema_name].get(key)
    if spec is None:
        return
    _check_value(path, value, spec[0], spec[2])
    if schema_name == "bearing" and isinstance(data.get("bearings", {}).get(parts[1]), dict):
        _validate_bearing(f"bearings.{parts[1]}", {**data["bearings"][parts[1]], key: value},
                          data["operating"]["speed_range_rpm"], data.get("rig", {}).get("plausibility_checks", True) is not False)
        return
    if data.get("rig", {}).get("plausibility_checks", True) is not False:
        _check_plausible(path, schema_name, key, value)


def _numbers(data: Mapping[str, Any]):
    """(path, schema name, key, value) of every field of the rig's named tables."""
    for top, kind in TOP_LEVEL.items():
        if top not in data or kind == "free":
            continue
        tables = data[top].items() if kind.endswith("*") else [(None, data[top])]
        for name, table in tables:
            base = top if name is None else f"{top}.{name}"
            for key, value in table.items():
                yield f"{base}.{key}", kind.rstrip("*"), key, value
                if key == "tooth" and isinstance(value, dict):
                    yield from ((f"{base}.tooth.{k}", "tooth", k, v) for k, v in value.items())
                if key == "sections" and isinstance(value, list):
                    for i, sec in enumerate(value):
                        yield from ((f"{base}.sections[{i}].{k}", "section", k, v) for k, v in sec.items())


def validate(data: Mapping[str, Any]) -> None:
    """Validate a rig dict completely; raise :class:`RigError` naming the first bad field."""
    for key in data:
        if key not in TOP_LEVEL:
            raise RigError(f"{key} is not a known top-level table (known: {', '.join(TOP_LEVEL)})")
    for key in REQUIRED_TOP:
        if key not in data:
            raise RigError(f"[{key}] is missing from the rig file")
    for key, kind in TOP_LEVEL.items():
        if key not in data or kind == "free":
            continue
        if kind.endswith("*"):
            group = data[key]
            if not isinstance(group, dict) or (not group and key != "couplings"):
                raise RigError(f"[{key}] must hold at least one named table, got {group!r}")
            for name, table in group.items():
                _validate_table(f"{key}.{name}", table, kind[:-1])
        else:
            _validate_table(key, data[key], kind)
    for name, shaft in data["shafts"].items():
        if shaft["material"] not in data["materials"]:
            raise RigError(f"shafts.{name}.material = {shaft['material']!r} is not defined in [materials]")
        if not shaft["sections"]:
            raise RigError(f"shafts.{name}.sections must not be empty")
        for i, sec in enumerate(shaft["sections"]):
            _validate_table(f"shafts.{name}.sections[{i}]", sec, "section")
            if sec.get("inner_diameter_m", 0.0) >= sec["outer_diameter_m"]:
                raise RigError(f"shafts.{name}.sections[{i}].inner_diameter_m = {sec['inner_diameter_m']!r} must be "
                               f"below outer_diameter_m = {sec['outer_diameter_m']!r}")
    for name, disk in data.get("disks", {}).items():
        direct = all(k in disk for k in ("mass_kg", "diametral_inertia_kg_m2", "polar_inertia_kg_m2"))
        geometric = all(k in disk for k in ("outer_diameter_m", "width_m", "material"))
        if not (direct or geometric):
            raise RigError(f"disks.{name} needs mass_kg, diametral_inertia_kg_m2 and polar_inertia_kg_m2, "
                           "or outer_diameter_m, width_m and material")
        if geometric and disk["material"] not in data["materials"]:
            raise RigError(f"disks.{name}.material = {disk['material']!r} is not defined in [materials]")
    for name, cpl in data.get("couplings", {}).items():
        has_k = "lateral_stiffness_N_per_m" in cpl and "angular_stiffness_N_m_per_rad" in cpl
        if not has_k and "tooth" not in cpl:
            raise RigError(f"couplings.{name} needs lateral_stiffness_N_per_m and angular_stiffness_N_m_per_rad, "
                           "or a [couplings.{name}.tooth] geometry")
        if ("lateral_damping_times_omega_N_per_m" in cpl) != ("reference_friction_torque_Nm" in cpl) and \
                "lateral_damping_times_omega_N_per_m" in cpl:
            raise RigError(f"couplings.{name}.lateral_damping_times_omega_N_per_m needs reference_friction_torque_Nm "
                           "(the μT at which the coefficient was given, as in Table 1)")
    for name, bearing in data["bearings"].items():
        _validate_bearing(f"bearings.{name}", bearing, data["operating"]["speed_range_rpm"],
                          data["rig"].get("plausibility_checks", True) is not False)
    lo, hi = data["operating"]["speed_range_rpm"]
    mcos = data["operating"].get("max_operating_speed_rpm")
    if mcos is not None and not (lo <= mcos <= hi):
        raise RigError(f"operating.max_operating_speed_rpm = {mcos!r} must lie in speed_range_rpm {[lo, hi]!r}")
    sfd = data.get("sfd")
    if sfd is not None:
        direct = "damping_N_s_per_m" in sfd
        geometric = all(k in sfd for k in ("journal_radius_m", "land_length_m", "radial_clearance_m", "viscosity_Pa_s"))
        if not (direct or geometric):
            raise RigError("sfd needs damping_N_s_per_m, or journal_radius_m, land_length_m, radial_clearance_m "
                           "and viscosity_Pa_s (short-bearing damping)")
    check_plausible(data)


_POSITIVE_SUPPORT = ("stiffness_N_per_m", "kxx_N_per_m", "kyy_N_per_m")
_NONNEGATIVE_SUPPORT = ("damping_N_s_per_m", "cxx_N_s_per_m", "cyy_N_s_per_m")


def _validate_bearing(path: str, table: Mapping[str, Any], speed_range_rpm, plausible: bool = True) -> None:
    """A support is isotropic (``stiffness_N_per_m``, ``damping_N_s_per_m``) or directional
    (``kxx_N_per_m`` and ``kyy_N_per_m``, the other six coefficients optional), never both; with
    ``speed_rpm`` (strictly ascending, covering the analysed speed range: no extrapolation) any
    coefficient may be a list of the same length. Direct stiffness > 0, direct damping >= 0,
    every value finite and, unless the rig opts out, within :data:`PLAUSIBLE`."""
    iso = [k for k in ISOTROPIC_SUPPORT_KEYS if k in table]
    directional = [k for k in DIRECTIONAL_SUPPORT_KEYS if k in table]
    if iso and directional:
        raise RigError(f"{path} mixes {iso[0]} with {directional[0]}: give stiffness_N_per_m (isotropic) or "
                       "kxx_N_per_m and kyy_N_per_m (directional), not both")
    if not directional and "stiffness_N_per_m" not in table:
        raise RigError(f"{path}.stiffness_N_per_m is missing (or give kxx_N_per_m and kyy_N_per_m)")
    if directional:
        for k in ("kxx_N_per_m", "kyy_N_per_m"):
            if k not in table:
                raise RigError(f"{path}.{k} is missing (a directional support needs kxx_N_per_m and kyy_N_per_m)")
    speeds = table.get("speed_rpm")
    if speeds is not None:
        if len(speeds) < 2 or not all(isinstance(v, NUM) and not isinstance(v, bool) and math.isfinite(v) for v in speeds):
            raise RigError(f"{path}.speed_rpm must be a list of at least two speeds in r/min, got {speeds!r}")
        if any(b <= a for a, b in zip(speeds, speeds[1:])) or speeds[0] < 0:
            raise RigError(f"{path}.speed_rpm must ascend strictly from >= 0, got {speeds!r}")
        lo, hi = speed_range_rpm
        if speeds[0] > lo or speeds[-1] < hi:
            raise RigError(f"{path}.speed_rpm = [{speeds[0]!r} ... {speeds[-1]!r}] does not cover operating.speed_range_rpm "
                           f"= {list(speed_range_rpm)!r}: the coefficients are not extrapolated")
    for key in iso + directional:
        value = table[key]
        values = value if isinstance(value, list) else [value]
        if isinstance(value, list):
            if speeds is None:
                raise RigError(f"{path}.{key} is a list: give the speeds it is tabulated at as {path}.speed_rpm")
            if len(value) != len(speeds):
                raise RigError(f"{path}.{key} has {len(value)} values for the {len(speeds)} speeds of speed_rpm")
        for i, v in enumerate(values):
            where = f"{path}.{key}" + (f"[{i}]" if isinstance(value, list) else "")
            if isinstance(v, bool) or not isinstance(v, NUM) or not math.isfinite(v):
                raise RigError(f"{where} must be a finite number, got {v!r}")
            if key in _POSITIVE_SUPPORT and v <= 0:
                raise RigError(f"{where} must be > 0, got {v!r}")
            if key in _NONNEGATIVE_SUPPORT and v < 0:
                raise RigError(f"{where} must be >= 0, got {v!r}")
            if plausible:
                _check_plausible(where, "bearing", key, v)


@dataclass(frozen=True)
class Rig:
    """A validated rig: the file's content (``data``), where it came from, and its hash."""

    data: dict = field(repr=False)
    path: str | None = None

    def __post_init__(self) -> None:
        validate(self.data)

    @property
    def name(self) -> str:
        return self.data["rig"]["name"]

    def content_hash(self) -> str:
        """SHA-256 of the canonical JSON of the rig's content (after overrides)."""
        return hashlib.sha256(json.dumps(self.data, sort_keys=True, default=repr).encode()).hexdigest()

    def get(self, path: str) -> Any:
        return get_path(self.data, path)

    def has_number(self, path: str) -> bool:
        """Whether ``path`` (``table.name.field``) is a numeric field of the rig file (what
        :meth:`with_numbers` can set)."""
        parts = path.split(".")
        if len(parts) != 3 or not isinstance(self.data.get(parts[0], {}).get(parts[1]), dict):
            return False
        value = self.data[parts[0]][parts[1]].get(parts[2])
        return isinstance(value, NUM) and not isinstance(value, bool)

    def with_numbers(self, values: Mapping[str, int | float]) -> "Rig":
        """A new rig with existing numeric fields replaced, by dotted path ``table.name.field``:
        each value is checked by :func:`check_field` (type, range, plausible magnitude) and only
        the tables on its path are copied. The rest of the file is unchanged and was validated,
        and no cross-field rule of :func:`validate` reads a number's value, so the whole-file
        validation is not repeated (the fast path for the structural samples of ``forward``)."""
        data = dict(self.data)
        for path, value in values.items():
            if not self.has_number(path):
                raise RigError(f"{path} is not a number of the rig file: set it with with_overrides")
            check_field(self.data, path, value)
            head, name, leaf = path.split(".")
            if data[head] is self.data[head]:
                data[head] = dict(self.data[head])
            if data[head][name] is self.data[head][name]:
                data[head][name] = dict(self.data[head][name])
            data[head][name][leaf] = value
        new = object.__new__(Rig)  # every changed field checked above; see the docstring
        object.__setattr__(new, "data", data)
        object.__setattr__(new, "path", self.path)
        return new

    def with_overrides(self, overrides: Mapping[str, Any]) -> "Rig":
        """A new rig with values replaced; names are short names or dotted paths (see module doc)."""
        data = copy.deepcopy(self.data)
        for name, value in overrides.items():
            for path in expand_name(self.data, name):
                set_path(data, path, value)
        return Rig(data, self.path)


def expand_name(data: Mapping[str, Any], name: str) -> list[str]:
    """Dotted paths that a parameter name sets; raise :class:`RigError` for an unknown name."""
    target = SHORT_NAMES.get(name, name)
    if target.startswith("couplings.*."):
        leaf = target.split(".", 2)[2]
        if not data.get("couplings"):
            raise RigError(f"parameter {name!r} sets every spline coupling, and the rig has none")
        return [f"couplings.{c}.{leaf}" for c in data["couplings"]]
    if target.startswith("sfd.") and "sfd" not in data:
        raise RigError(f"parameter {name!r} needs an [sfd] table in the rig")
    try:
        get_path(data, target)
    except KeyError:
        parent, _, leaf = target.rpartition(".")
        # A dotted path may set an optional field that the file leaves at its default.
        try:
            table = get_path(data, parent) if parent else None
        except KeyError:
            table = None
        if isinstance(table, dict) and _optional_field_allowed(parent, leaf):
            return [target]
        short = ", ".join(SHORT_NAMES)
        raise RigError(f"unknown parameter {name!r}: not a short name ({short}) nor a path in the rig file") from None
    return [target]


def _optional_field_allowed(parent: str, leaf: str) -> bool:
    parts = parent.split(".")
    kinds = {"operating": "operating", "model": "model", "sfd": "sfd"}
    if len(parts) == 1 and parts[0] in kinds:
        return leaf in SCHEMA[kinds[parts[0]]]
    groups = {"couplings": "coupling", "bearings": "bearing", "disks": "disk", "cross_couplings": "cross_coupling",
              "materials": "material"}
    if len(parts) == 2 and parts[0] in groups:
        return leaf in SCHEMA[groups[parts[0]]]
    return False


def get_path(data: Mapping[str, Any], path: str) -> Any:
    node: Any = data
    for part in path.split("."):
        if isinstance(node, list):
            try:
                node = node[int(part)]
            except (ValueError, IndexError):
                raise KeyError(path) from None
        elif isinstance(node, dict) and part in node:
            node = node[part]
        else:
            raise KeyError(path)
    return node


def set_path(data: dict, path: str, value: Any) -> None:
    parts = path.split(".")
    node: Any = data
    for part in parts[:-1]:
        node = node[int(part)] if isinstance(node, list) else node[part]
    leaf = parts[-1]
    if hasattr(value, "item"):
        value = value.item()  # NumPy scalar → Python
    if isinstance(node, list):
        node[int(leaf)] = value
    else:
        node[leaf] = value


def load_rig(path: str | Path) -> Rig:
    """Read and validate a rig TOML file."""
    p = Path(path)
    if not p.is_file():
        raise RigError(f"rig file not found: {p}")
    try:
        data = tomllib.loads(p.read_bytes().decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise RigError(f"{p}: not UTF-8 text: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise RigError(f"{p}: TOML syntax error: {exc}") from None
    try:
        return Rig(data, str(p))
    except RigError as exc:
        raise RigError(f"{p}: {exc}") from None
