"""Geometry of an involute side-fit spline member and the profile of its tooth.

Dai et al. 2023 (MMT 181, 105200), section 2.1 and Table 1: the spline data (module, teeth,
pressure angle, face width, materials) and, from them, the tooth profile s(x) that the Improved
Integral Method of :mod:`uqspline.physics.tooth` integrates (Eqs. 1-7).  Coordinates of a tooth:
``x`` is the height above the root section along the tooth centre line and ``s(x)`` the half
tooth thickness normal to it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from scipy.interpolate import PchipInterpolator

__all__ = [
    "PLANE_STRAIN_WIDTH_RATIO",
    "SplineGeometry",
    "ToothProfile",
    "involute",
    "involute_tooth_profile",
    "mating_internal_spline",
    "tooth_frame",
    "tooth_half_angle",
    "uniform_tooth_profile",
]

PlaneCondition = Literal["strain", "stress", "auto"]
SplineKind = Literal["external", "internal"]


#: Face width over tooth height above which ``plane='auto'`` takes plane strain.  A common
#: rule of thumb for gear teeth (wide face: plane strain, narrow face: plane stress).
PLANE_STRAIN_WIDTH_RATIO = 5.0


def involute(angle_rad: np.ndarray | float) -> np.ndarray | float:
    """Involute function inv(a) = tan(a) - a."""
    return np.tan(angle_rad) - angle_rad


@dataclass(frozen=True)
class SplineGeometry:
    """One member (external or internal) of an involute side-fit spline.

    Parameters
    ----------
    teeth : int
        Number of teeth n (>= 3, Eq. 15 needs n >= 3).
    module_m : float
        Module m (m).
    face_width_m : float
        Tooth (face) width b (m), the length of engagement.
    pressure_angle_rad : float
        Pressure angle phi at the pitch circle (rad), in (0, 45 deg).  Default 30 deg, the
        standard involute spline (ANSI B92.1, ISO 4156).
    addendum_coeff : float
        Tip of the tooth beyond the pitch circle, in modules (outwards for an external
        tooth, inwards for an internal one).  Default 0.5 (ISO 4156 / ANSI B92.1, 30 deg:
        major diameter of the external and minor diameter of the internal = m (n +/- 1)).
    dedendum_coeff : float
        Root below the pitch circle of the tooth, in modules.  Default 0.75: ISO 4156 30 deg
        flat root (external root diameter m (n - 1.5), internal m (n + 1.5)); ANSI B92.1
        flat root gives 0.675, fillet root 0.9.
    youngs_modulus_Pa : float
        Young's modulus E (Pa); steel 2.06e11.
    poisson_ratio : float
        Poisson's ratio nu, in (0, 0.5).
    plane : {'auto', 'strain', 'stress'}
        Equivalent modulus Ee: plane strain E / (1 - nu^2) for a wide face, plane stress E
        for a narrow one.  ``'auto'`` takes plane strain when b >= 5 x tooth height (always
        the case for the splines of the paper, b / h > 10).
    kind : {'external', 'internal'}
        External (shaft) or internal (sleeve) spline.
    rim_radius_m : float or None
        External: bore radius of the shaft (None or 0 = solid).  Internal: outer radius of
        the sleeve (None = thick rim).  Enters only km through Sainsot's hfi.
    """

    teeth: int
    module_m: float
    face_width_m: float
    pressure_angle_rad: float = math.radians(30.0)
    addendum_coeff: float = 0.5
    dedendum_coeff: float = 0.75
    youngs_modulus_Pa: float = 2.06e11
    poisson_ratio: float = 0.3
    plane: PlaneCondition = "auto"
    kind: SplineKind = "external"
    rim_radius_m: float | None = None

    def __post_init__(self) -> None:
        if isinstance(self.teeth, bool) or not isinstance(self.teeth, (int, np.integer)):
            raise ValueError(f"teeth must be an integer, got {self.teeth!r}")
        if self.teeth < 3:
            raise ValueError(f"teeth must be >= 3, got {self.teeth}")
        for name in ("module_m", "face_width_m", "youngs_modulus_Pa"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be > 0, got {value!r}")
        if not (0.0 < self.pressure_angle_rad < math.radians(45.0)):
            raise ValueError(
                "pressure_angle_rad must be in (0, 0.7854) (0 to 45 deg), "
                f"got {self.pressure_angle_rad!r}"
            )
        if not (0.0 < self.addendum_coeff <= 1.5):
            raise ValueError(f"addendum_coeff must be in (0, 1.5], got {self.addendum_coeff!r}")
        if not (0.0 < self.dedendum_coeff <= 2.0):
            raise ValueError(f"dedendum_coeff must be in (0, 2], got {self.dedendum_coeff!r}")
        if not (0.0 < self.poisson_ratio < 0.5):
            raise ValueError(f"poisson_ratio must be in (0, 0.5), got {self.poisson_ratio!r}")
        if self.plane not in ("auto", "strain", "stress"):
            raise ValueError(f"plane must be 'auto', 'strain' or 'stress', got {self.plane!r}")
        if self.kind not in ("external", "internal"):
            raise ValueError(f"kind must be 'external' or 'internal', got {self.kind!r}")
        if self.root_radius_m <= 0:
            raise ValueError(
                f"dedendum_coeff={self.dedendum_coeff} puts the root radius at "
                f"{self.root_radius_m:.4g} m <= 0 for teeth={self.teeth}"
            )
        if self.rim_radius_m is not None:
            if self.kind == "external" and not (0 <= self.rim_radius_m < self.root_radius_m):
                raise ValueError(
                    "rim_radius_m (bore radius of an external spline) must be in "
                    f"[0, root radius {self.root_radius_m:.4g} m), got {self.rim_radius_m!r}"
                )
            if self.kind == "internal" and not (self.rim_radius_m > self.root_radius_m):
                raise ValueError(
                    "rim_radius_m (outer radius of an internal spline) must exceed the root "
                    f"radius {self.root_radius_m:.4g} m, got {self.rim_radius_m!r}"
                )
        # The involute exists only outside the base circle: an internal tooth (tip inside
        # the pitch circle) must keep its tip there.
        if self.kind == "internal" and self.tip_radius_m <= self.base_radius_m:
            raise ValueError(
                f"addendum_coeff={self.addendum_coeff} puts the internal tip radius "
                f"{self.tip_radius_m:.4g} m inside the base circle {self.base_radius_m:.4g} m "
                f"(teeth={self.teeth}); use more teeth or a smaller addendum"
            )
        if tooth_half_angle(self, self.tip_radius_m) <= 0:
            raise ValueError(
                f"addendum_coeff={self.addendum_coeff} gives a pointed tooth (no thickness at "
                f"the tip radius {self.tip_radius_m:.4g} m) for teeth={self.teeth}"
            )

    @property
    def pitch_radius_m(self) -> float:
        """Pitch radius m n / 2 (m): the default force action radius r of Eqs. 22-31."""
        return self.module_m * self.teeth / 2.0

    @property
    def base_radius_m(self) -> float:
        """Base circle radius r_p cos(phi) (m)."""
        return self.pitch_radius_m * math.cos(self.pressure_angle_rad)

    @property
    def tip_radius_m(self) -> float:
        """Radius of the tooth tip (m): outside the pitch circle if external, inside if internal."""
        sign = 1.0 if self.kind == "external" else -1.0
        return self.pitch_radius_m + sign * self.addendum_coeff * self.module_m

    @property
    def root_radius_m(self) -> float:
        """Radius of the (flat) root circle (m)."""
        sign = -1.0 if self.kind == "external" else 1.0
        return self.pitch_radius_m + sign * self.dedendum_coeff * self.module_m

    @property
    def tooth_height_m(self) -> float:
        """Radial tooth height (addendum + dedendum) m (m)."""
        return (self.addendum_coeff + self.dedendum_coeff) * self.module_m

    @property
    def plane_condition(self) -> Literal["strain", "stress"]:
        """Plane condition used for Ee (``'auto'`` resolved by b vs tooth height)."""
        if self.plane != "auto":
            return self.plane
        wide = self.face_width_m >= PLANE_STRAIN_WIDTH_RATIO * self.tooth_height_m
        return "strain" if wide else "stress"

    @property
    def equivalent_modulus_Pa(self) -> float:
        """Equivalent modulus Ee (Pa) of Eqs. 1-7: E / (1 - nu^2) in plane strain, else E."""
        if self.plane_condition == "strain":
            return self.youngs_modulus_Pa / (1.0 - self.poisson_ratio**2)
        return self.youngs_modulus_Pa

    @property
    def shear_modulus_Pa(self) -> float:
        """Shear modulus G = E / (2 (1 + nu)) (Pa) of Eq. 3."""
        return self.youngs_modulus_Pa / (2.0 * (1.0 + self.poisson_ratio))


def tooth_half_angle(geometry: SplineGeometry, radius_m: np.ndarray | float) -> np.ndarray | float:
    """Angular half thickness beta(r) (rad) of the tooth at radius r (on or above the base).

    External tooth with arc thickness pi m / 2 at the pitch circle (side fit, no clearance):
    beta = pi / (2 n) + inv(phi) - inv(alpha_r); the internal tooth fills the space between
    two external teeth: beta = pi / n - that.  Below the base circle (external teeth of small
    n or large dedendum) the flank continues along the radial line tangent to the involute
    there, i.e. beta is held at its base-circle value.
    """
    r = np.maximum(np.asarray(radius_m, dtype=float), geometry.base_radius_m)
    alpha = np.arccos(geometry.base_radius_m / r)
    external = math.pi / (2 * geometry.teeth) + involute(geometry.pressure_angle_rad) - involute(alpha)
    if geometry.kind == "external":
        return external
    return math.pi / geometry.teeth - external


@dataclass(frozen=True, eq=False)
class ToothProfile:
    """Tooth of a cantilever shape: half thickness s(x) sampled along its height.

    Parameters
    ----------
    height_m : array_like
        Heights x above the root section (m), strictly increasing from 0 to the tip x_n.
    half_thickness_m : array_like
        Half tooth thickness s(x) (m) at those heights, > 0.  Interpolated monotonically
        (PCHIP) between samples, so a constant profile is integrated exactly.
    face_width_m : float
        Face width b (m).
    """

    height_m: np.ndarray
    half_thickness_m: np.ndarray
    face_width_m: float
    _interp: PchipInterpolator = field(init=False, repr=False)

    def __post_init__(self) -> None:
        x = np.array(self.height_m, dtype=float)
        s = np.array(self.half_thickness_m, dtype=float)
        if x.ndim != 1 or x.shape != s.shape or x.size < 2:
            raise ValueError(
                "height_m and half_thickness_m must be 1-D arrays of equal length >= 2, got "
                f"shapes {x.shape} and {s.shape}"
            )
        if x[0] != 0.0:
            raise ValueError(f"height_m must start at 0 (the root section), got {x[0]!r}")
        if np.any(np.diff(x) <= 0):
            raise ValueError("height_m must be strictly increasing")
        if not np.all(np.isfinite(s)) or np.any(s <= 0):
            raise ValueError(f"half_thickness_m must be > 0, got min {s.min()!r}")
        if not (np.isfinite(self.face_width_m) and self.face_width_m > 0):
            raise ValueError(f"face_width_m must be > 0, got {self.face_width_m!r}")
        x.setflags(write=False)
        s.setflags(write=False)
        object.__setattr__(self, "height_m", x)
        object.__setattr__(self, "half_thickness_m", s)
        object.__setattr__(self, "_interp", PchipInterpolator(x, s))

    @property
    def tip_height_m(self) -> float:
        """Tip height x_n = r_n of Eq. 7 (m)."""
        return float(self.height_m[-1])

    def half_thickness(self, height_m: np.ndarray | float) -> np.ndarray | float:
        """Half thickness s(x) (m) at heights x (m)."""
        return self._interp(height_m)

    def half_thickness_slope(self, height_m: np.ndarray | float) -> np.ndarray | float:
        """ds/dx (dimensionless) at heights x (m)."""
        return self._interp.derivative()(height_m)


def uniform_tooth_profile(height_m: float, half_thickness_m: float, face_width_m: float) -> ToothProfile:
    """Rectangular tooth of constant half thickness (the closed-form test case)."""
    if not (height_m > 0):
        raise ValueError(f"height_m must be > 0, got {height_m!r}")
    return ToothProfile(
        np.array([0.0, height_m]), np.full(2, float(half_thickness_m)), face_width_m
    )


def tooth_frame(geometry: SplineGeometry, radius_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Height above the root section and chordal half thickness at profile radii r."""
    beta = tooth_half_angle(geometry, radius_m)
    along_axis = radius_m * np.cos(beta)
    half_thickness = radius_m * np.sin(beta)
    r_root = geometry.root_radius_m
    axis_at_root = r_root * math.cos(float(tooth_half_angle(geometry, r_root)))
    # External teeth grow outwards from the root, internal teeth inwards.
    height = along_axis - axis_at_root if geometry.kind == "external" else axis_at_root - along_axis
    return height, half_thickness


def involute_tooth_profile(geometry: SplineGeometry, n_points: int = 401) -> ToothProfile:
    """Flank profile of one tooth of ``geometry``, from its root circle to its tip.

    Involute above the base circle, radial line below it (see ``tooth_half_angle``); the fillet of
    a flat-root spline is not modelled.  Heights are along the tooth centre line measured
    from the root chord, thicknesses are chordal (normal to the centre line).
    """
    if n_points < 16:
        raise ValueError(f"n_points must be >= 16, got {n_points}")
    r_root, r_tip = geometry.root_radius_m, geometry.tip_radius_m
    # Cosine spacing clusters samples at the root (where 1/s^3 matters most) and the tip.
    u = 0.5 * (1.0 - np.cos(np.linspace(0.0, math.pi, n_points)))
    radii = r_root + (r_tip - r_root) * u
    rb = geometry.base_radius_m
    if geometry.kind == "external" and r_root < rb < r_tip:
        radii = np.unique(np.append(radii, rb))  # keep the kink of the flank as a node
    height, half_thickness = tooth_frame(geometry, radii)
    order = np.argsort(height)
    height, half_thickness = height[order], half_thickness[order]
    height[0] = 0.0  # exact zero at the root chord (round-off)
    return ToothProfile(height, half_thickness, geometry.face_width_m)


def mating_internal_spline(external: SplineGeometry, rim_radius_m: float | None = None) -> SplineGeometry:
    """Internal spline conjugate to ``external``: same n, m, phi, b, proportions, material."""
    if external.kind != "external":
        raise ValueError(f"external.kind must be 'external', got {external.kind!r}")
    return SplineGeometry(
        teeth=external.teeth,
        module_m=external.module_m,
        face_width_m=external.face_width_m,
        pressure_angle_rad=external.pressure_angle_rad,
        addendum_coeff=external.addendum_coeff,
        dedendum_coeff=external.dedendum_coeff,
        youngs_modulus_Pa=external.youngs_modulus_Pa,
        poisson_ratio=external.poisson_ratio,
        plane=external.plane,
        kind="internal",
        rim_radius_m=rim_radius_m,
    )


