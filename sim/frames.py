"""The scenario's local frame: WGS-84 geodetic <-> ECEF <-> local ENU around one origin.

Every scenario has one :class:`GeoOrigin`; positions are metres east (x), north (y) and up (z) of
it. The conversion is exact (no flat-earth approximation): geodetic -> ECEF with the WGS-84
ellipsoid, then the ECEF offset from the origin rotated into the origin's east/north/up axes.
Latitudes are **geodetic** (JSBSim's ``position/lat-geod-deg``), not geocentric: at 30 deg N the
two differ by ~0.17 deg (~18 km).

Design choice for the vertical axis: ``z`` is the altitude above MSL (the raw-parquet contract in
``docs/architecture.md``), not the tangent-plane "up" component, which falls away with the earth's
curvature (``d**2 / 2R``, ~0.8 km at 100 km) and would make a level flight look like a descent.
Likewise x and y are the east/north components of the point *on the ellipsoid* below the
aircraft, so a climb does not move an aircraft horizontally (the normal at 100 km is tilted by
~0.9 deg). ``GeoOrigin.alt_m`` is the origin's own height (for exporters that need a reference
altitude); it does not shift z, so altitudes in scenario files, commands and records are one
quantity.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# WGS-84 ellipsoid
WGS84_A_M = 6378137.0
WGS84_F = 1.0 / 298.257223563
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)  # first eccentricity squared
WGS84_B_M = WGS84_A_M * (1.0 - WGS84_F)
_EP2 = (WGS84_A_M**2 - WGS84_B_M**2) / WGS84_B_M**2  # second eccentricity squared


@dataclass(frozen=True)
class GeoOrigin:
    """Geodetic origin of a scenario's local ENU frame (WGS-84, geodetic latitude)."""

    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0

    def __post_init__(self) -> None:
        if not -90.0 < self.lat_deg < 90.0:
            raise ValueError(f"origin latitude {self.lat_deg} outside (-90, 90) deg")
        if not -180.0 <= self.lon_deg <= 360.0:
            raise ValueError(f"origin longitude {self.lon_deg} outside [-180, 360] deg")


def ecef_from_geodetic(lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
    """WGS-84 geodetic (geodetic latitude) -> earth-centred earth-fixed metres."""
    lat = math.radians(lat_deg)
    lon = math.radians(lon_deg)
    sin_lat = math.sin(lat)
    n = WGS84_A_M / math.sqrt(1.0 - WGS84_E2 * sin_lat * sin_lat)  # prime-vertical radius
    r_xy = (n + alt_m) * math.cos(lat)
    return r_xy * math.cos(lon), r_xy * math.sin(lon), (n * (1.0 - WGS84_E2) + alt_m) * sin_lat


def geodetic_from_ecef(x: float, y: float, z: float) -> tuple[float, float, float]:
    """ECEF metres -> WGS-84 geodetic (lat, lon in degrees, height in m).

    Bowring's closed form followed by one Newton-style refinement: sub-millimetre anywhere near
    the surface, which is all a flight scenario needs.
    """
    p = math.hypot(x, y)
    lon = math.atan2(y, x)
    theta = math.atan2(z * WGS84_A_M, p * WGS84_B_M)
    lat = math.atan2(
        z + _EP2 * WGS84_B_M * math.sin(theta) ** 3,
        p - WGS84_E2 * WGS84_A_M * math.cos(theta) ** 3,
    )
    for _ in range(2):
        sin_lat = math.sin(lat)
        n = WGS84_A_M / math.sqrt(1.0 - WGS84_E2 * sin_lat * sin_lat)
        h = p / math.cos(lat) - n
        lat = math.atan2(z, p * (1.0 - WGS84_E2 * n / (n + h)))
    sin_lat = math.sin(lat)
    n = WGS84_A_M / math.sqrt(1.0 - WGS84_E2 * sin_lat * sin_lat)
    h = p / math.cos(lat) - n
    return math.degrees(lat), math.degrees(lon), h


class EnuProjector:
    """Precomputed origin ECEF and rotation, so per-sample conversions are a few flops."""

    def __init__(self, origin: GeoOrigin):
        self.origin = origin
        self._x0, self._y0, self._z0 = ecef_from_geodetic(origin.lat_deg, origin.lon_deg, 0.0)
        lat = math.radians(origin.lat_deg)
        lon = math.radians(origin.lon_deg)
        self._sl, self._cl = math.sin(lat), math.cos(lat)
        self._so, self._co = math.sin(lon), math.cos(lon)
        # the products to_en multiplies by, as its expressions group them: -so * dx is (-so) * dx,
        # -sl * co * dx is ((-sl) * co) * dx, and sl * so * dy is (sl * so) * dy
        self._neg_so = -self._so
        self._neg_sl_co = -self._sl * self._co
        self._sl_so = self._sl * self._so

    def to_enu(self, lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
        """Geodetic -> (x east, y north) of the surface point below, z = altitude MSL (m)."""
        east, north = self.to_en(lat_deg, lon_deg)
        return east, north, alt_m

    def to_en(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        """(x east, y north) of the surface point below a geodetic point: :meth:`to_enu` without
        the altitude, which passes through. Called per aircraft per control step, so the ECEF
        conversion of the surface point (:func:`ecef_from_geodetic` at height 0) is written out
        here, the same operations in the same order, with the origin's products precomputed."""
        lat = math.radians(lat_deg)
        lon = math.radians(lon_deg)
        sin_lat = math.sin(lat)
        n = WGS84_A_M / math.sqrt(1.0 - WGS84_E2 * sin_lat * sin_lat)
        r_xy = (n + 0.0) * math.cos(lat)
        dx = r_xy * math.cos(lon) - self._x0
        dy = r_xy * math.sin(lon) - self._y0
        dz = (n * (1.0 - WGS84_E2) + 0.0) * sin_lat - self._z0
        return self._neg_so * dx + self._co * dy, self._neg_sl_co * dx - self._sl_so * dy + self._cl * dz

    def to_geodetic(self, x_m: float, y_m: float, z_m: float) -> tuple[float, float, float]:
        """Inverse of :meth:`to_enu`: the surface point with those east/north offsets, at z.

        The up component of that surface point (the curvature drop) is found by fixed-point
        iteration on its height; < 1 mm after a few rounds at scenario ranges.
        """
        up = 0.0
        for _ in range(8):
            ex = -self._so * x_m - self._sl * self._co * y_m + self._cl * self._co * up
            ey = self._co * x_m - self._sl * self._so * y_m + self._cl * self._so * up
            ez = self._cl * y_m + self._sl * up
            _, _, h = geodetic_from_ecef(self._x0 + ex, self._y0 + ey, self._z0 + ez)
            up -= h  # dh/dup ~ 1 near the origin
            if abs(h) < 1e-5:
                break
        lat, lon, _ = geodetic_from_ecef(
            self._x0 + (-self._so * x_m - self._sl * self._co * y_m + self._cl * self._co * up),
            self._y0 + (self._co * x_m - self._sl * self._so * y_m + self._cl * self._so * up),
            self._z0 + (self._cl * y_m + self._sl * up),
        )
        return lat, lon, z_m


def enu_from_geodetic(
    origin: GeoOrigin, lat_deg: float, lon_deg: float, alt_m: float
) -> tuple[float, float, float]:
    """(x east, y north, z altitude) metres of a geodetic point in ``origin``'s frame."""
    return EnuProjector(origin).to_enu(lat_deg, lon_deg, alt_m)


def geodetic_from_enu(
    origin: GeoOrigin, x_m: float, y_m: float, z_m: float
) -> tuple[float, float, float]:
    """(lat_deg geodetic, lon_deg, alt_m) of a local point; inverse of :func:`enu_from_geodetic`."""
    return EnuProjector(origin).to_geodetic(x_m, y_m, z_m)


def wrap_pi(angle_rad):
    """Wrap an angle (float or numpy array) to (-pi, pi]; -pi maps to +pi."""
    if isinstance(angle_rad, np.ndarray):
        wrapped = np.remainder(angle_rad + np.pi, 2.0 * np.pi) - np.pi
        return np.where(wrapped <= -np.pi, wrapped + 2.0 * np.pi, wrapped)
    wrapped = math.remainder(angle_rad, 2.0 * math.pi)  # in [-pi, pi]
    return math.pi if wrapped <= -math.pi else wrapped

