"""From a rig file to physics objects: the finite-element rotor, the spline couplings and the SFD.

:func:`build_model` turns a validated :class:`uqspline.rig.Rig` into a :class:`RigModel`:
Timoshenko beam elements per shaft section, rigid disks, bearings, cross-coupled stiffnesses,
spline couplings (KL, KA from the tooth stiffness, Eqs. 15, 21; friction coefficients of
Eqs. 26, 31 at run time) and the SFD (Eqs. 73-74), with the model-form options of the rig's
``[model]`` table. The matrices are assembled later, once, by :func:`uqspline.physics.model.prepare`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Mapping

import numpy as np

from uqspline.physics import sfd as sfdlib
from uqspline.physics.rotor import (BeamElement, Bearing, CouplingLink, CrossCoupledStiffness, Disk, Rotor,
                                    cowper_shear_coefficient, lateral_dof, needs_real_coordinates)
from uqspline.physics.spline import ModelForm, SplineCoupling
from uqspline.physics.supports import SupportCoefficients
from uqspline.rig import Rig, RigError

__all__ = ["RPM", "OperatingPoint", "OperatingPoints", "RigModel", "SFDModel", "build_model", "rad_s_to_rpm", "rpm_to_rad_s"]

RPM = 2 * np.pi / 60  # rad/s per r/min


def rpm_to_rad_s(x):
    return np.asarray(x, dtype=float) * RPM


def rad_s_to_rpm(x):
    return np.asarray(x, dtype=float) / RPM


@dataclass(frozen=True)
class SFDModel:
    """The squeeze film damper of the rig: where it is and how its damping is obtained."""

    node: int
    damping_N_s_per_m: float | None
    geometry: sfdlib.SFDGeometry | None
    viscosity_Pa_s: float | None
    reference_gas_fraction: float
    reference_pressure_Pa: float
    vapour_pressure_Pa: float
    ambient_pressure_Pa: float
    film_auto: bool = False
    dynamic_pressure_orbit_ratio: float = 0.1
    dynamic_pressure_whirl_rad_s: float = 0.0

    def damping(self, supply_pressure_gauge_Pa=0.0, reference_gas_fraction=None, damping_N_s_per_m=None):
        """Damping cxx = cyy (Eq. 52), N·s/m: given directly, or short-bearing (π/2π film)
        reduced by the gas fraction of Eqs. 73–74 at the gauge supply pressure. Under
        ``film = "auto"`` the film is full (2π) where the supply pressure reaches the peak
        dynamic pressure of an orbit of ``dynamic_pressure_orbit_ratio`` whirling at the maximum
        operating speed (:func:`uqspline.physics.sfd.flooded_film`), cavitated (π) elsewhere."""
        if damping_N_s_per_m is not None:
            return np.asarray(damping_N_s_per_m, dtype=float)
        if self.geometry is None:
            return np.asarray(self.damping_N_s_per_m, dtype=float)
        beta0 = self.reference_gas_fraction if reference_gas_fraction is None else reference_gas_fraction
        c = np.asarray(sfdlib.sfd_damping(
            self.geometry, self.viscosity_Pa_s, beta0, supply_pressure_gauge_Pa,
            ambient_pressure_Pa=self.ambient_pressure_Pa, vapour_pressure_Pa=self.vapour_pressure_Pa,
            reference_pressure_Pa=self.reference_pressure_Pa,
        ), dtype=float)
        if not self.film_auto:
            return c
        # the geometry holds the pi film; a full film has twice its direct damping
        return c * np.where(self.flooded(supply_pressure_gauge_Pa), 2.0, 1.0)

    def flooded(self, supply_pressure_gauge_Pa=0.0):
        """Full (2π) film at this gauge supply pressure (only meaningful under ``film = "auto"``)."""
        if self.geometry is None:
            return np.zeros(np.shape(supply_pressure_gauge_Pa), dtype=bool)
        if not self.film_auto:
            return np.full(np.shape(supply_pressure_gauge_Pa), self.geometry.film == "2pi")
        return sfdlib.flooded_film(self.geometry, self.viscosity_Pa_s, supply_pressure_gauge_Pa,
                                   self.dynamic_pressure_whirl_rad_s, self.dynamic_pressure_orbit_ratio)


@dataclass(frozen=True)
class RigModel:
    """Physics objects of a rig (no assembled matrices)."""

    rig: Rig
    rotor: Rotor  # without the SFD (its damping changes per sample)
    couplings: tuple[SplineCoupling, ...]
    form: ModelForm
    sfd: SFDModel | None
    node_labels: tuple[str, ...]
    unbalance_kg_m: np.ndarray = field(repr=False)  # complex, per full DOF
    speed_range_rad_s: tuple[float, float] = (0.0, 0.0)
    max_operating_speed_rad_s: float = 0.0
    scan_step_rad_s: float = 0.0
    threshold_tolerance_rad_s: float = 0.0
    reduced_modes: int = 4
    real_coordinates: bool = False
    reduction_tolerance: float = 1e-5

    def operating_point(self) -> "OperatingPoint":
        op = self.rig.data["operating"]
        q = tuple(c.q_N_per_m for c in self.rotor.cross_couplings)
        c_sfd, flooded = 0.0, False
        if self.sfd is not None:
            supply = op.get("sfd_supply_pressure_gauge_Pa", 0.0)
            c_sfd = float(self.sfd.damping(supply))
            flooded = bool(self.sfd.flooded(supply))
        return OperatingPoint(
            mu=float(op["friction_coefficient"]),
            torque_Nm=float(op["torque_Nm"]),
            clearances_m=tuple(c.clearance_m for c in self.couplings),
            sfd_damping_N_s_per_m=c_sfd,
            cross_coupling_N_per_m=q,
            sfd_flooded=flooded,
        )


@dataclass(frozen=True)
class OperatingPoint:
    """What changes per sample without reassembling: μ, T (every coupling), each coupling's
    clearance (m), the SFD damping (N·s/m) and the cross-coupled stiffnesses Q (N/m);
    ``sfd_flooded`` records whether that damping is of a full (2π) film."""

    mu: float
    torque_Nm: float
    clearances_m: tuple[float, ...]
    sfd_damping_N_s_per_m: float = 0.0
    cross_coupling_N_per_m: tuple[float, ...] = ()
    sfd_flooded: bool = False

    def __post_init__(self) -> None:
        if not (0.0 <= self.mu <= 1.5) or not math.isfinite(self.mu):
            raise ValueError(f"mu must be in [0, 1.5], got {self.mu!r}")
        if not (self.torque_Nm >= 0) or not math.isfinite(self.torque_Nm):
            raise ValueError(f"torque_Nm must be >= 0, got {self.torque_Nm!r}")
        for i, c in enumerate(self.clearances_m):
            if not (c >= 0) or not math.isfinite(c):
                raise ValueError(f"clearance_m of coupling {i} must be >= 0, got {c!r}")
        if not (self.sfd_damping_N_s_per_m >= 0) or not math.isfinite(self.sfd_damping_N_s_per_m):
            raise ValueError(f"sfd_damping_N_s_per_m must be >= 0, got {self.sfd_damping_N_s_per_m!r}")


@dataclass(frozen=True)
class OperatingPoints:
    """A batch of S operating points as arrays: mu (S,), torque_Nm (S,), clearances_m (S, nc),
    sfd_damping_N_s_per_m (S,), cross_coupling_N_per_m (S, nq)."""

    mu: np.ndarray
    torque_Nm: np.ndarray
    clearances_m: np.ndarray
    sfd_damping_N_s_per_m: np.ndarray
    cross_coupling_N_per_m: np.ndarray

    @classmethod
    def of(cls, points) -> "OperatingPoints":
        points = list(points)
        nq = len(points[0].cross_coupling_N_per_m) if points else 0
        nc = len(points[0].clearances_m) if points else 0
        return cls(
            np.array([p.mu for p in points], dtype=float),
            np.array([p.torque_Nm for p in points], dtype=float),
            np.array([p.clearances_m for p in points], dtype=float).reshape(len(points), nc),
            np.array([p.sfd_damping_N_s_per_m for p in points], dtype=float),
            np.array([p.cross_coupling_N_per_m for p in points], dtype=float).reshape(len(points), nq),
        )

    def __len__(self) -> int:
        return self.mu.shape[0]

    def take(self, rows) -> "OperatingPoints":
        rows = np.asarray(rows)
        return OperatingPoints(self.mu[rows], self.torque_Nm[rows], self.clearances_m[rows],
                               self.sfd_damping_N_s_per_m[rows], self.cross_coupling_N_per_m[rows])


def _disk_from_table(name: str, table: Mapping, node: int, materials: Mapping) -> Disk:
    if "mass_kg" in table:
        return Disk(node, table["mass_kg"], table["diametral_inertia_kg_m2"], table["polar_inertia_kg_m2"], name)
    rho = materials[table["material"]]["density_kg_per_m3"]
    do, di, w = table["outer_diameter_m"], table.get("inner_diameter_m", 0.0), table["width_m"]
    if di >= do:
        raise RigError(f"disks.{name}.inner_diameter_m = {di!r} must be below outer_diameter_m = {do!r}")
    m = rho * np.pi / 4 * (do**2 - di**2) * w
    jp = m * (do**2 + di**2) / 8
    jd = jp / 2 + m * w**2 / 12
    return Disk(node, float(m), float(jd), float(jp), name)


def _coupling_stiffness(name: str, table: Mapping, tooth_cache: dict | None = None) -> tuple[float, float]:
    """KL, KA given directly, or from the tooth geometry through the Improved Integral Method.

    ``tooth_cache`` (a dict the caller holds, e.g. for the samples of one forward call) keeps the
    tooth-pair stiffness per geometry: the integral is the costly part of building a model."""
    if "lateral_stiffness_N_per_m" in table:
        return float(table["lateral_stiffness_N_per_m"]), float(table["angular_stiffness_N_m_per_rad"])
    from uqspline.physics import tooth as toothlib
    from uqspline.physics.spline import angular_stiffness, lateral_stiffness

    t = table["tooth"]
    kwargs = dict(teeth=table["teeth"], module_m=t["module_m"], pressure_angle_rad=math.radians(table["pressure_angle_deg"]),
                  face_width_m=table["face_width_m"])
    for key in ("addendum_coeff", "dedendum_coeff", "youngs_modulus_Pa", "poisson_ratio", "plane"):
        if key in t:
            kwargs[key] = t[key]
    # Every compliance of the Improved Integral Method is ∝ 1/b (A, I and the root stiffness ∝ b):
    # with the plane condition fixed, k is computed per unit face width, always (so a cached and a
    # fresh value are the same number), and one entry serves every face width.
    width = float(kwargs["face_width_m"])
    per_width = t.get("plane") in ("strain", "stress") and math.isfinite(width) and width > 0
    if per_width:
        kwargs["face_width_m"] = 1.0
    key = (tuple(sorted((k, repr(v)) for k, v in kwargs.items())), repr(t.get("internal_rim_radius_m")))
    if tooth_cache is not None and key in tooth_cache:
        k = tooth_cache[key]
    else:
        try:
            geometry = toothlib.SplineGeometry(**kwargs)
            internal = toothlib.mating_internal_spline(geometry, t.get("internal_rim_radius_m"))
            k = toothlib.tooth_pair_stiffness(geometry, internal)
        except (ValueError, TypeError) as exc:
            raise RigError(f"couplings.{name}.tooth: {exc}") from None
        if tooth_cache is not None:
            tooth_cache[key] = k
    if per_width:
        k = k * width
    return float(lateral_stiffness(table["teeth"], k)), float(angular_stiffness(table["teeth"], k, table["face_width_m"]))


def _shaft_nodes(d: Mapping) -> tuple[list[BeamElement], list[str], list[float], dict[str, list[tuple[float, int]]]]:
    """Timoshenko beam elements of every shaft section, node labels, axial positions (m) and,
    per shaft, its (position, node) stations."""
    materials = d["materials"]
    beams: list[BeamElement] = []
    labels: list[str] = []
    positions: list[float] = []
    node_of: dict[str, list[tuple[float, int]]] = {}
    for sname, shaft in d["shafts"].items():
        mat = materials[shaft["material"]]
        E, nu, rho = mat["youngs_modulus_Pa"], mat["poisson_ratio"], mat["density_kg_per_m3"]
        G = E / (2 * (1 + nu))
        z = float(shaft["start_m"])
        first = len(labels)
        labels.append(f"{sname}@{z:.4f}")
        positions.append(z)
        node_of[sname] = [(z, first)]
        for sec in shaft["sections"]:
            ne = sec.get("elements", 1)
            le = sec["length_m"] / ne
            do, di = sec["outer_diameter_m"], sec.get("inner_diameter_m", 0.0)
            kappa = cowper_shear_coefficient(do, di, nu)
            # Internal damping of the section, else of its material (Kelvin-Voigt time, loss factor).
            eta_v = sec.get("internal_damping_s", mat.get("internal_damping_s", 0.0))
            eta_h = sec.get("loss_factor", mat.get("loss_factor", 0.0))
            for _ in range(ne):
                beams.append(BeamElement(len(labels) - 1, le, do, di, E, G, rho, kappa, eta_v, eta_h))
                z += le
                labels.append(f"{sname}@{z:.4f}")
                positions.append(z)
                node_of[sname].append((z, len(labels) - 1))
    return beams, labels, positions, node_of


def _node_locator(node_of: Mapping[str, list[tuple[float, int]]]):
    """``node(path, ref)``: the node at ``ref["shaft"]``, ``ref["at_m"]`` (RigError naming ``path``)."""
    def node(path: str, ref: Mapping) -> int:
        sname = ref["shaft"]
        if sname not in node_of:
            raise RigError(f"{path}.shaft = {sname!r} is not a shaft of the rig (shafts: {', '.join(node_of)})")
        for z, idx in node_of[sname]:
            if abs(z - ref["at_m"]) < 1e-9 + 1e-9 * abs(z):
                return idx
        stations = ", ".join(f"{z:.4g}" for z, _ in node_of[sname])
        raise RigError(f"{path}.at_m = {ref['at_m']!r} is not a node of shaft {sname!r} (nodes at {stations} m)")

    return node


def _spline_couplings(d: Mapping, node, tooth_cache: dict | None = None) -> tuple[list[CouplingLink], list[SplineCoupling], list[Disk]]:
    """Per coupling: its link (KL, KA of Eqs. 15, 21), its physics object and its two spline halves."""
    links, couplings, halves = [], [], []
    for name, t in d.get("couplings", {}).items():
        ne, ni = node(f"couplings.{name}.external", t["external"]), node(f"couplings.{name}.internal", t["internal"])
        if ne == ni:
            raise RigError(f"couplings.{name}: external and internal are the same node")
        kl, ka = _coupling_stiffness(name, t, tooth_cache)
        links.append(CouplingLink(ne, ni, kl, ka, name))
        for part, nd in (("external_spline", ne), ("internal_spline", ni)):
            p = t[part]
            halves.append(Disk(nd, p["mass_kg"], p["diametral_inertia_kg_m2"], p["polar_inertia_kg_m2"], f"{name}.{part}"))
        phi = math.radians(t["pressure_angle_deg"])
        cpl = SplineCoupling(
            name=name, lateral_stiffness_N_per_m=kl, angular_stiffness_N_m_per_rad=ka, teeth=t["teeth"],
            pitch_radius_m=t["pitch_radius_m"], pressure_angle_rad=phi, face_width_m=t["face_width_m"],
            axial_length_m=t["axial_length_m"], clearance_m=t["clearance_m"],
            external_mass_kg=t["external_spline"]["mass_kg"], internal_mass_kg=t["internal_spline"]["mass_kg"],
            relative_eccentricity_m=t.get("relative_eccentricity_m", 0.0), slip_threshold_Nm=t.get("slip_threshold_Nm", 0.48),
            viscous_lateral_damping_N_s_per_m=t.get("viscous_lateral_damping_N_s_per_m", 0.0),
            viscous_angular_damping_N_m_s_per_rad=t.get("viscous_angular_damping_N_m_s_per_rad", 0.0),
            damping_law=t.get("damping_law"),
        )
        couplings.append(_with_table1_amplitudes(cpl, t))
    return links, couplings, halves


def _sfd_model(d: Mapping, node) -> SFDModel | None:
    """The squeeze film damper of the rig (a damping value, or a geometry for Eqs. 73-74)."""
    s = d.get("sfd")
    if s is None:
        return None
    geom = None
    film = s.get("film", "pi")
    if "journal_radius_m" in s and "damping_N_s_per_m" not in s:
        geom = sfdlib.SFDGeometry(s["journal_radius_m"], s["land_length_m"], s["radial_clearance_m"],
                                  "pi" if film == "auto" else film, s.get("orbit_eccentricity_ratio", 0.0))
    amb = s.get("ambient_pressure_Pa", sfdlib.STANDARD_ATMOSPHERE_PA)
    op = d["operating"]
    whirl = op.get("max_operating_speed_rpm", op["speed_range_rpm"][1]) * RPM
    return SFDModel(node("sfd", s), s.get("damping_N_s_per_m"), geom, s.get("viscosity_Pa_s"),
                    s.get("reference_gas_fraction", 0.0), s.get("reference_pressure_Pa", amb),
                    s.get("vapour_pressure_Pa", sfdlib.DEFAULT_VAPOUR_PRESSURE_PA), amb,
                    film_auto=film == "auto", dynamic_pressure_orbit_ratio=s.get("dynamic_pressure_orbit_ratio", 0.1),
                    dynamic_pressure_whirl_rad_s=whirl)


def build_model(rig: Rig, tooth_cache: dict | None = None) -> RigModel:
    """Turn a validated rig into physics objects (see ``docs/rig_format.md``); ``tooth_cache``:
    see :func:`_coupling_stiffness`."""
    d = rig.data
    beams, labels, positions, node_of = _shaft_nodes(d)
    node = _node_locator(node_of)
    materials = d["materials"]
    disks = [_disk_from_table(n, t, node(f"disks.{n}", t), materials) for n, t in d.get("disks", {}).items()]
    op = d["operating"]
    lo, hi = op["speed_range_rpm"]
    bearings, supports = [], []
    for n, t in d["bearings"].items():
        b, extra = _support(n, t, node(f"bearings.{n}", t), 0.5 * (lo + hi) * RPM)
        bearings.append(b)
        if extra is not None:
            supports.append(extra)
    cross = [CrossCoupledStiffness(node(f"cross_couplings.{n}", t), t["q_N_per_m"], n)
             for n, t in d.get("cross_couplings", {}).items()]
    links, couplings, halves = _spline_couplings(d, node, tooth_cache)
    disks += halves
    sfd_model = _sfd_model(d, node)
    rotor = Rotor(len(labels), tuple(beams), tuple(disks), tuple(bearings), (), tuple(links), tuple(cross), tuple(positions),
                  tuple(supports))
    unb = np.zeros(rotor.n_dof, dtype=complex)
    for n, t in d.get("unbalance", {}).items():
        unb[lateral_dof(node(f"unbalance.{n}", t))] += t["amount_kg_m"] * np.exp(1j * math.radians(t.get("phase_deg", 0.0)))
    m = d.get("model", {})
    form_fields = {k: m[k] for k in ("damping_law", "amplitude_law", "slip_criterion", "omega_reference", "omega_unit",
                                     "locked_coupling", "omega_floor_rad_s", "gamma_max") if k in m}
    real = m.get("formulation", "auto") == "real" or needs_real_coordinates(rotor)
    return RigModel(
        rig=rig, rotor=rotor, couplings=tuple(couplings), form=ModelForm(**form_fields), sfd=sfd_model,
        node_labels=tuple(labels), unbalance_kg_m=unb,
        speed_range_rad_s=(lo * RPM, hi * RPM),
        max_operating_speed_rad_s=op.get("max_operating_speed_rpm", hi) * RPM,
        scan_step_rad_s=op.get("scan_step_rpm", 200.0) * RPM,
        threshold_tolerance_rad_s=op.get("threshold_tolerance_rpm", 0.1) * RPM,
        reduced_modes=m.get("reduced_modes", 4),
        real_coordinates=real,
        reduction_tolerance=m.get("reduction_tolerance", 1e-5),
    )


def _support(name: str, t: Mapping, node: int, reference_speed_rad_s: float) -> tuple[Bearing, SupportCoefficients | None]:
    """A rig bearing as its isotropic reference (:class:`Bearing`, assembled with the rotor) and,
    when it is more than that (directional, cross-coupled or tabulated), the
    :class:`SupportCoefficients` whose remainder the state space adds per speed."""
    def value(key):
        v = t.get(key, 0.0)
        return np.asarray(v, dtype=float) if isinstance(v, list) else float(v)

    if "kxx_N_per_m" in t:
        coeffs = tuple(value(k) for k in ("kxx_N_per_m", "kxy_N_per_m", "kyx_N_per_m", "kyy_N_per_m",
                                          "cxx_N_s_per_m", "cxy_N_s_per_m", "cyx_N_s_per_m", "cyy_N_s_per_m"))
    else:
        k, c = value("stiffness_N_per_m"), value("damping_N_s_per_m")
        coeffs = (k, 0.0, 0.0, k, c, 0.0, 0.0, c)
    speeds = np.asarray(t["speed_rpm"], dtype=float) * RPM if "speed_rpm" in t else None
    if speeds is not None:
        reference_speed_rad_s = float(np.clip(reference_speed_rad_s, speeds[0], speeds[-1]))
    sc = SupportCoefficients(node, name, coeffs, speeds, reference_speed_rad_s)
    k_ref, c_ref = sc.reference()
    bearing = Bearing(node, k_ref, c_ref, t.get("angular_stiffness_N_m_per_rad", 0.0), name)
    return bearing, (sc if sc.varies else None)


def _with_table1_amplitudes(cpl: SplineCoupling, t: Mapping) -> SplineCoupling:
    """A coupling given by its Table-1 damping coefficients: CL·ω and CA·ω at a reference μT fix
    the effective amplitudes δ0 = 2μT/(rπ cos²φ · CLω) and α0 = μTb/(2rπ cos²φ · CAω) (Eqs. 26, 31);
    they are stored as offsets added to the clearance-based amplitudes of Eq. 32 (so a clearance
    of 0 reproduces the table exactly, and a sampled clearance adds to it)."""
    if "lateral_damping_times_omega_N_per_m" not in t:
        return cpl
    mut = t["reference_friction_torque_Nm"]
    c2 = math.cos(cpl.pressure_angle_rad) ** 2
    d0 = 2 * mut / (cpl.pitch_radius_m * math.pi * c2 * t["lateral_damping_times_omega_N_per_m"])
    a0 = mut * cpl.face_width_m / (2 * cpl.pitch_radius_m * math.pi * c2 * t["angular_damping_times_omega_N_m_per_rad"])
    return replace(cpl, lateral_amplitude_offset_m=d0, angular_amplitude_offset_rad=a0)
