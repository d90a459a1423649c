"""Switching functions w(s) of the sliding mode laws (thesis eq. 47, 51–56).

Each is a small frozen object that says which compiled branch of the law to
take and with which layer width. Laws accept either one of these objects or
its name (``"sign"``, ``"sat"``, ``"boundary_layer"``).
"""

from __future__ import annotations

from dataclasses import dataclass

from mfsmc._validation import check_positive
from mfsmc.controllers import law


@dataclass(frozen=True)
class Sign:
    """w = K·sgn(s): the discontinuous law of eq. 47, with sgn(0) = 0."""

    name = "sign"
    code = law.SIGN

    def initial_phi(self, lam: float, eta: float) -> float:
        """The layer width carried in the controller memory (unused: 0)."""
        return 0.0


@dataclass(frozen=True)
class Saturation:
    """w = K·sat(s/φ) with a fixed layer width φ (the appendix's ``signum_sw=0``).

    Parameters
    ----------
    phi : float
        Layer width φ > 0.
    """

    phi: float
    name = "sat"
    code = law.SAT

    def __post_init__(self) -> None:
        check_positive("phi", self.phi)

    def initial_phi(self, lam: float, eta: float) -> float:
        """The fixed width φ."""
        return float(self.phi)


@dataclass(frozen=True)
class BoundaryLayer:
    """w = (K − φ̇)·sat(s/φ) with φ̇ = −λφ + η (eq. 54–56).

    Parameters
    ----------
    phi0 : float or None
        Initial width φ(0) > 0. None (default) takes the thesis's φ(0) = η/λ,
        the equilibrium of φ̇ = −λφ + η: the layer then stays constant at η/λ.

    Notes
    -----
    φ is advanced once per sample by the exact solution of the linear layer
    dynamics over the sample period, φ_{k+1} = η/λ + (φ_k − η/λ)·e^{−λ·Ts}.
    """

    phi0: float | None = None
    name = "boundary_layer"
    code = law.BOUNDARY_LAYER

    def __post_init__(self) -> None:
        if self.phi0 is not None:
            check_positive("phi", self.phi0)

    def initial_phi(self, lam: float, eta: float) -> float:
        """φ(0): ``phi0`` if given, else η/λ."""
        return float(self.phi0) if self.phi0 is not None else eta / lam


@dataclass(frozen=True)
class SuperTwisting:
    """w = k1·|s|^½·sgn(s) + v with v_{k+1} = v_k + Ts·k2·sgn(s): Levant's super-twisting on the same estimate.

    A second-order sliding mode: s and ṡ are driven to zero with a continuous
    w, the discontinuity hidden in v's integral. Its sliding condition is the
    sign law's, with the quasi-sliding band 2·k1·Ts.

    Parameters
    ----------
    k1, k2 : float
        The gains > 0.
    """

    k1: float
    k2: float
    name = "super_twisting"
    code = law.SUPER_TWISTING

    def __post_init__(self) -> None:
        check_positive("k1", self.k1)
        check_positive("k2", self.k2)

    def initial_phi(self, lam: float, eta: float) -> float:
        """The layer width carried in the controller memory (unused: 0)."""
        return 0.0


Switching = Sign | Saturation | BoundaryLayer | SuperTwisting

SWITCHING_NAMES = ("sign", "sat", "boundary_layer", "super_twisting")
BAND_CONDITION = ("sign", "super_twisting")  # sliding condition s·ṡ ≤ −η|s| but for a quasi-sliding band; else |s| ≤ φ


def make_switching(switching: str | Switching, phi: float | None, k1: float | None = None,
                   k2: float | None = None) -> Switching:  # fmt: skip
    """Build a switching object from a name and an optional width.

    Parameters
    ----------
    switching : {"sign", "sat", "boundary_layer"} or switching object
        The switching function.
    phi : float or None
        For ``"sat"`` the fixed width (required); for ``"boundary_layer"`` the
        initial width (default η/λ); ignored for ``"sign"`` (must be None).

    Examples
    --------
    >>> make_switching("sat", 0.1)
    Saturation(phi=0.1)
    """
    if isinstance(switching, Sign | Saturation | BoundaryLayer | SuperTwisting):
        if phi is not None or k1 is not None or k2 is not None:
            raise ValueError("phi, k1 and k2 must be None when switching is given as an object")
        return switching
    if switching == "super_twisting":
        if phi is not None:
            raise ValueError(f"phi applies to 'sat' and 'boundary_layer', not to 'super_twisting' (got phi={phi})")
        if k1 is None or k2 is None:
            raise ValueError("k1 and k2 are required for switching='super_twisting' (both > 0)")
        return SuperTwisting(float(k1), float(k2))
    if k1 is not None or k2 is not None:
        raise ValueError(f"k1 and k2 apply to switching='super_twisting' only, not to {switching!r}")
    if switching == "sign":
        if phi is not None:
            raise ValueError(f"phi applies to 'sat' and 'boundary_layer', not to 'sign' (got phi={phi})")
        return Sign()
    if switching == "sat":
        if phi is None:
            raise ValueError("phi is required for switching='sat' (the layer width, > 0)")
        return Saturation(float(phi))
    if switching == "boundary_layer":
        return BoundaryLayer(None if phi is None else float(phi))
    raise ValueError(f"switching must be one of {SWITCHING_NAMES} or a switching object, got {switching!r}")

