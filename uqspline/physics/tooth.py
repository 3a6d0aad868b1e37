"""Tooth-pair stiffness of an involute spline by the Improved Integral Method.

Dai et al. 2023 (MMT 181, 105200), section 2.1, Eqs. (1)-(9); restated in
``/work/shared/paper_notes.md`` section 1.  A spline tooth is a cantilever built in at its
root section and loaded at the force action point (r1, t1) by a unit force F along the line
of action, split into a tangential part Ft (bending the tooth) and a radial part Fr
(compressing it).  Each deflection component is returned separately per unit force (m/N);
Eq. (8) projects them on the line of action and Eq. (9) puts the external and the internal
tooth in series.

Coordinates of a tooth (the paper's r and t): ``x`` is the height above the root section
along the tooth centre line (0 at the root, ``h`` at the load point, ``x_n`` at the tip) and
``s(x)`` the half tooth thickness normal to it.  The cross-section is a rectangle of
thickness 2 s and face width b: A = 2 s b, I = (2 s)^3 b / 12.

Readings taken where the paper's text is ambiguous (see ``docs/tooth_stiffness.md``):

* Eq. (5): the printed lever arm ``b`` is taken as the half thickness ``s`` at the load
  point (the radial displacement of the load point is s times the root rotation; with ``s``
  the bending and root terms of Eq. 8 become the energy-consistent squares).
* Eq. (6): the factor 2 is kept as printed (``radial_compression_factor=2``); 1 would be the
  usual bar compression.
* Eq. (3): printed without a shear coefficient, i.e. kappa = 1 (``shear_coefficient=1``);
  5/6 (Timoshenko, rectangle) is available.
* Eq. (7), garbled in the text: read as a series of tangential strips between the tooth
  centre line and the loaded flank, the strip at half-thickness t having the height r(t) of
  the flank where the half thickness equals t, plus a core strip of width t_n and height r_n
  (tip):  delta_ct = Ft / (Ee b) * [t_n / r_n + integral_{t_n}^{t_1} dt / r(t)].  This matches
  the printed pieces ``t_n / (Ee b r_n)`` and ``- integral_{t1}^{tn} dt / (Ee r b)``.
* Eq. (8): ``angle_convention='paper'`` uses the pressure angle phi as printed;
  ``'tooth_frame'`` uses the angle between the force and the normal to the tooth centre line
  at the load point (alpha(r1) -/+ the angular half thickness, external/internal).
* km (refs. 21, 22 of the paper are not given): the moment term of the fillet-foundation
  formula of Sainsot, Velex & Duverger (2004), km = Ee b Sf^2 / L*(hfi, theta_f); the other
  terms of that formula (shear and compression of the body) have no place in Eqs. (4)-(5)
  and are left out, as in the paper.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from uqspline.physics.spline_geometry import (SplineGeometry, ToothProfile, involute, involute_tooth_profile,
                                              mating_internal_spline, tooth_frame, tooth_half_angle,
                                              uniform_tooth_profile)

__all__ = [
    "SplineGeometry",
    "ToothProfile",
    "ToothCompliance",
    "involute",
    "uniform_tooth_profile",
    "involute_tooth_profile",
    "mating_internal_spline",
    "root_rotation_stiffness",
    "profile_compliance",
    "tooth_compliance",
    "tooth_pair_stiffness",
]

AngleConvention = Literal["paper", "tooth_frame"]
RootModel = Literal["sainsot", "weber", "rigid"]

# Sainsot, Velex & Duverger (2004), J. Mech. Des. 126(4) 748-752, Table 1: coefficients of
# X*(hfi, theta_f) = A/theta_f^2 + B hfi^2 + C hfi/theta_f + D/theta_f + E hfi + F.  Only
# L* (the moment term) enters km.  Fitted for 1.4 <= hfi <= 7 and 0.01 <= theta_f <= 0.12
# rad; over that range L* stays between 6.82 and 6.94, so clipping to it costs little.
_SAINSOT_L = (-5.574e-5, -1.9986e-3, -2.3015e-4, 4.7702e-3, 0.0271, 6.8045)
_SAINSOT_HFI_RANGE = (1.4, 7.0)
_SAINSOT_THETA_RANGE = (0.01, 0.12)
# O'Donnell (1960) / Weber (1949): rotation of a tooth root on an elastic half plane,
# theta = 16.67 M / (pi E b Sf^2).
_WEBER_L = 16.67 / math.pi


def _sainsot_L(hfi: float, theta_f_rad: float) -> float:
    """L*(hfi, theta_f) of Sainsot et al. (2004), arguments clipped to its fitted range."""
    h = float(np.clip(hfi, *_SAINSOT_HFI_RANGE))
    t = float(np.clip(theta_f_rad, *_SAINSOT_THETA_RANGE))
    a, b, c, d, e, f = _SAINSOT_L
    return a / t**2 + b * h**2 + c * h / t + d / t + e * h + f


def root_rotation_stiffness(geometry: SplineGeometry, model: RootModel = "sainsot") -> float:
    """Root-rotation stiffness km (N m/rad) of a tooth on its rim, Eqs. (4)-(5).

    ``'sainsot'``: moment term of the fillet-foundation deflection of Sainsot, Velex &
    Duverger, "Contribution of gear body to tooth deflections - a new bidimensional analytical
    formula", J. Mech. Des. 126 (2004) 748-752:
    ``delta_f = F cos^2(phi) / (E b) * L* (u_f / S_f)^2 + ...`` with u_f the lever arm along
    the centre line; the moment M = F cos(phi) u_f then turns the root by M / km with
    km = Ee b S_f^2 / L*(hfi, theta_f).  S_f = root chord thickness, theta_f = S_f / (2 r_f),
    hfi = r_f / r_int (r_int bore radius; solid shaft -> upper end of the fitted range).  An
    internal spline sleeve of rim thickness t_rim is mapped to the external body with the same
    relative rim thickness, hfi = 1 / (1 - t_rim / r_f) (thick rim -> upper end).
    ``'weber'``: tooth on an elastic half plane, Weber (1949) / O'Donnell (1960),
    km = pi Ee b S_f^2 / 16.67.  ``'rigid'``: km = inf.
    """
    if model == "rigid":
        return math.inf
    r_f = geometry.root_radius_m
    s_f = r_f * math.sin(float(tooth_half_angle(geometry, r_f)))  # half root chord
    root_chord = 2.0 * s_f
    if model == "weber":
        coeff = _WEBER_L
    elif model == "sainsot":
        rim = geometry.rim_radius_m
        if geometry.kind == "external":
            hfi = math.inf if not rim else r_f / rim
        else:
            rim_thickness = math.inf if rim is None else rim - r_f
            hfi = r_f / (r_f - rim_thickness) if rim_thickness < r_f else math.inf
        coeff = _sainsot_L(hfi, s_f / r_f)
    else:
        raise ValueError(f"model must be 'sainsot', 'weber' or 'rigid', got {model!r}")
    return geometry.equivalent_modulus_Pa * geometry.face_width_m * root_chord**2 / coeff


@dataclass(frozen=True)
class ToothCompliance:
    """Deflection components of one tooth per unit force F (m/N), Eqs. (1)-(8).

    Tangential components are along Ft, radial ones along the tooth centre line (positive
    away from the root), as in the paper; ``total_m_per_N`` is Eq. (8).
    """

    bending_tangential_m_per_N: float
    """delta_bt, Eq. 1."""
    bending_radial_m_per_N: float
    """delta_br, Eq. 2 (radial displacement of the load point from the bending rotation)."""
    shear_m_per_N: float
    """delta_qt, Eq. 3."""
    root_rotation_tangential_m_per_N: float
    """delta_mt, Eq. 4."""
    root_rotation_radial_m_per_N: float
    """delta_mr, Eq. 5 (lever arm s, see module docstring)."""
    compression_radial_m_per_N: float
    """delta_cr, Eq. 6 (negative: the load point moves towards the root)."""
    compression_tangential_m_per_N: float
    """delta_ct, Eq. 7 (reconstructed, see module docstring)."""
    load_angle_rad: float
    """Angle between the force and the normal to the tooth centre line used in Eq. 8."""
    load_height_m: float
    """Height h of the load point above the root section."""
    load_half_thickness_m: float
    """Half thickness s = t1 at the load point."""

    @property
    def tangential_m_per_N(self) -> float:
        """delta_bt + delta_qt + delta_mt + delta_ct."""
        return (
            self.bending_tangential_m_per_N
            + self.shear_m_per_N
            + self.root_rotation_tangential_m_per_N
            + self.compression_tangential_m_per_N
        )

    @property
    def radial_m_per_N(self) -> float:
        """delta_br + delta_mr + delta_cr."""
        return (
            self.bending_radial_m_per_N
            + self.root_rotation_radial_m_per_N
            + self.compression_radial_m_per_N
        )

    @property
    def total_m_per_N(self) -> float:
        """Total deflection along the line of action per unit force, Eq. (8)."""
        psi = self.load_angle_rad
        return self.tangential_m_per_N * math.cos(psi) - self.radial_m_per_N * math.sin(psi)


_GAUSS_NODES, _GAUSS_WEIGHTS = np.polynomial.legendre.leggauss(8)


def _integrate(func, breakpoints: np.ndarray, a: float, b: float) -> float:
    """Integral of ``func`` over [a, b]: 8-point Gauss-Legendre on each profile interval.

    The profile is a piecewise cubic (PCHIP) between its samples, so splitting at the samples
    keeps every panel smooth; a constant profile with two samples is integrated exactly.
    """
    inner = breakpoints[(breakpoints > a) & (breakpoints < b)]
    edges = np.concatenate(([a], inner, [b]))
    half = 0.5 * np.diff(edges)
    mid = 0.5 * (edges[1:] + edges[:-1])
    x = mid[:, None] + half[:, None] * _GAUSS_NODES[None, :]
    return float(np.sum(half[:, None] * _GAUSS_WEIGHTS[None, :] * func(x)))


def _checked_load_height(profile: ToothProfile, load_height_m: float) -> float:
    """The load height h, in (0, tip height] (a rounding excess above the tip is clipped)."""
    h = float(load_height_m)
    if not (0.0 < h <= profile.tip_height_m * (1 + 1e-12)):
        raise ValueError(f"load_height_m must be in (0, tip height {profile.tip_height_m:.4g} m], got {h!r}")
    return min(h, profile.tip_height_m)


def _check_positive(**values: float) -> None:
    for name, value in values.items():
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be > 0, got {value!r}")


def _tip_strips(profile: ToothProfile, h: float) -> float:
    """The bracket of Eq. 7 as reconstructed, t_n / r_n + integral dt / r(t) (dimensionless): strips between
    the centre line and the loaded flank; the integral over t from t_n to t_1 of dt / x(t) is,
    along the flank from the load point to the tip, the integral of -s'(x) / x dx."""
    x_n = profile.tip_height_m
    t_n = float(profile.half_thickness(x_n))
    strips = 0.0 if h >= x_n else _integrate(lambda x: -profile.half_thickness_slope(x) / x, profile.height_m, h, x_n)
    return t_n / x_n + strips


def profile_compliance(
    profile: ToothProfile,
    load_height_m: float,
    load_angle_rad: float,
    equivalent_modulus_Pa: float,
    shear_modulus_Pa: float,
    root_stiffness_Nm_per_rad: float = math.inf,
    *,
    shear_coefficient: float = 1.0,
    radial_compression_factor: float = 2.0,
) -> ToothCompliance:
    """Deflection components (m/N) of a cantilever tooth of any profile, Eqs. (1)-(8).

    Parameters
    ----------
    profile : ToothProfile
        Half thickness s(x) along the height.
    load_height_m : float
        Height h of the load point above the root section, 0 < h <= tip height.
    load_angle_rad : float
        Angle psi between the force and the normal to the centre line:
        Ft = F cos(psi) (bending), Fr = F sin(psi) (towards the root).
    equivalent_modulus_Pa, shear_modulus_Pa : float
        Ee and G.
    root_stiffness_Nm_per_rad : float
        km of Eqs. 4-5 (``inf`` = rigid root).
    shear_coefficient : float
        kappa in delta_qt = integral Ft / (kappa G A) dx; 1 as printed in Eq. 3.
    radial_compression_factor : float
        Factor of Eq. 6, 2 as printed.
    """
    h = _checked_load_height(profile, load_height_m)
    _check_positive(equivalent_modulus_Pa=equivalent_modulus_Pa, shear_modulus_Pa=shear_modulus_Pa,
                    shear_coefficient=shear_coefficient)
    if not (root_stiffness_Nm_per_rad > 0):
        raise ValueError(f"root_stiffness_Nm_per_rad must be > 0, got {root_stiffness_Nm_per_rad!r}")

    b = profile.face_width_m
    ee, g = float(equivalent_modulus_Pa), float(shear_modulus_Pa)
    ft, fr = math.cos(load_angle_rad), math.sin(load_angle_rad)  # unit force F = 1 N
    s1 = float(profile.half_thickness(h))
    nodes = profile.height_m

    def inertia(x):  # I(x) = (2 s)^3 b / 12
        return (2.0 * profile.half_thickness(x)) ** 3 * b / 12.0

    def area(x):  # A(x) = 2 s b
        return 2.0 * profile.half_thickness(x) * b

    def moment(x):  # bending moment at height x, Ft (h - x) - Fr s
        return ft * (h - x) - fr * s1

    # Eq. 1: the double integral of M/(Ee I) over [0, r] then over r in [0, h] equals the
    # single integral of M(x) (h - x) / (Ee I(x)) (order of integration swapped).
    d_bt = _integrate(lambda x: moment(x) * (h - x) / (ee * inertia(x)), nodes, 0.0, h)
    # Eq. 2: s times the slope at the load point.
    d_br = s1 * _integrate(lambda x: moment(x) / (ee * inertia(x)), nodes, 0.0, h)
    # Eq. 3.
    d_qt = _integrate(lambda x: ft / (shear_coefficient * g * area(x)), nodes, 0.0, h)
    # Eqs. 4-5 (lever arm s in Eq. 5).
    root_moment = ft * h - fr * s1
    d_mt = h * root_moment / root_stiffness_Nm_per_rad
    d_mr = s1 * root_moment / root_stiffness_Nm_per_rad
    # Eq. 6.
    d_cr = -radial_compression_factor * _integrate(lambda x: fr / (ee * area(x)), nodes, 0.0, h)
    d_ct = ft / (ee * b) * _tip_strips(profile, h)

    return ToothCompliance(
        bending_tangential_m_per_N=d_bt,
        bending_radial_m_per_N=d_br,
        shear_m_per_N=d_qt,
        root_rotation_tangential_m_per_N=d_mt,
        root_rotation_radial_m_per_N=d_mr,
        compression_radial_m_per_N=d_cr,
        compression_tangential_m_per_N=d_ct,
        load_angle_rad=float(load_angle_rad),
        load_height_m=h,
        load_half_thickness_m=s1,
    )


def tooth_compliance(
    geometry: SplineGeometry,
    load_radius_m: float | None = None,
    *,
    angle_convention: AngleConvention = "paper",
    root_model: RootModel = "sainsot",
    shear_coefficient: float = 1.0,
    radial_compression_factor: float = 2.0,
    n_points: int = 401,
) -> ToothCompliance:
    """Deflection components of one involute spline tooth per unit force (m/N), Eqs. (1)-(8).

    Parameters
    ----------
    geometry : SplineGeometry
        External or internal spline; an internal tooth is a cantilever built in at its root
        on the larger root circle and pointing inwards.
    load_radius_m : float, optional
        Radius r1 of the force action point; default the pitch radius (the equivalent force
        of a load spread uniformly over the flank acts near mid-height, i.e. the pitch point).
    angle_convention : {'paper', 'tooth_frame'}
        Angle of Eq. 8: the pressure angle phi as printed, or the angle between the force
        and the normal to the tooth centre line at the load point (alpha(r1) - beta(r1)
        external, alpha(r1) + beta(r1) internal).
    root_model : {'sainsot', 'weber', 'rigid'}
        km, see ``root_rotation_stiffness``.
    shear_coefficient, radial_compression_factor : float
        See ``profile_compliance``.
    n_points : int
        Samples of the flank profile.
    """
    r1 = geometry.pitch_radius_m if load_radius_m is None else float(load_radius_m)
    lo, hi = sorted((geometry.root_radius_m, geometry.tip_radius_m))
    if not (lo <= r1 <= hi) or r1 == geometry.root_radius_m:
        raise ValueError(
            f"load_radius_m must lie on the flank, between the root radius "
            f"{geometry.root_radius_m:.6g} m (excluded) and the tip radius "
            f"{geometry.tip_radius_m:.6g} m, got {r1!r}"
        )
    if r1 < geometry.base_radius_m:
        raise ValueError(
            f"load_radius_m {r1!r} is inside the base circle {geometry.base_radius_m:.6g} m"
        )
    profile = involute_tooth_profile(geometry, n_points)
    height, _ = tooth_frame(geometry, np.array([r1]))
    if angle_convention == "paper":
        psi = geometry.pressure_angle_rad
    elif angle_convention == "tooth_frame":
        alpha = math.acos(geometry.base_radius_m / r1)
        beta = float(tooth_half_angle(geometry, r1))
        psi = alpha - beta if geometry.kind == "external" else alpha + beta
    else:
        raise ValueError(f"angle_convention must be 'paper' or 'tooth_frame', got {angle_convention!r}")
    return profile_compliance(
        profile,
        float(np.clip(height[0], 1e-15, profile.tip_height_m)),
        psi,
        geometry.equivalent_modulus_Pa,
        geometry.shear_modulus_Pa,
        root_rotation_stiffness(geometry, root_model),
        shear_coefficient=shear_coefficient,
        radial_compression_factor=radial_compression_factor,
    )


def tooth_pair_stiffness(
    external: SplineGeometry,
    internal: SplineGeometry | None = None,
    load_radius_m: float | None = None,
    **options,
) -> float:
    """Stiffness k (N/m) of one meshing tooth pair, Eq. (9): k = F / (delta_ot + delta_it).

    Parameters
    ----------
    external : SplineGeometry
        External spline (``kind='external'``).
    internal : SplineGeometry, optional
        Internal spline (``kind='internal'``); default ``mating_internal_spline(external)``
        (thick sleeve).  It must mesh with ``external``: same teeth, module, pressure angle.
    load_radius_m : float, optional
        Common force action radius; default the pitch radius.
    **options
        Passed to ``tooth_compliance`` (``angle_convention``, ``root_model``, ...).

    Examples
    --------
    >>> ext = SplineGeometry(teeth=30, module_m=1.5e-3, face_width_m=0.02)
    >>> f"{tooth_pair_stiffness(ext):.3g} N/m"
    '1.36e+09 N/m'
    """
    if external.kind != "external":
        raise ValueError(f"external.kind must be 'external', got {external.kind!r}")
    if internal is None:
        internal = mating_internal_spline(external)
    if internal.kind != "internal":
        raise ValueError(f"internal.kind must be 'internal', got {internal.kind!r}")
    for name in ("teeth", "module_m", "pressure_angle_rad"):
        a, c = getattr(external, name), getattr(internal, name)
        if not math.isclose(a, c, rel_tol=1e-9):
            raise ValueError(f"internal.{name}={c!r} does not mesh with external.{name}={a!r}")
    r1 = external.pitch_radius_m if load_radius_m is None else load_radius_m
    delta_ot = tooth_compliance(external, r1, **options).total_m_per_N
    delta_it = tooth_compliance(internal, r1, **options).total_m_per_N
    return 1.0 / (delta_ot + delta_it)
