"""A planar surface of the world and its frame F_S (config/world.yaml ``world.surfaces.NAME``).

R_S = R_world_surface = [x_S y_S z_S] (columns in F_W):

- y_S = normal / |normal|: from free space into the surface, the push direction;
- x_S = the part of ``tangent`` orthogonal to y_S, normalised;
- z_S = x_S x y_S (right-handed).

The thesis wall (normal +y_W, tangent +x_W) gives R_S = I exactly, and then every transform below
skips the rotation (the thesis numbers stay bit-identical).  A surface is rejected (ConfigError
naming ``world.surfaces.NAME.<key>``) when its normal is not of unit length (within 1e-6) or is
more than :data:`MAX_INCLINATION_DEG` from horizontal (a wall inclined more than that from
vertical), or its tangent is zero or parallel to the normal.  (Negative friction is the schema's.)
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from aphi_base.errors import ConfigError

UNIT_TOLERANCE = 1e-6
"""| |normal| - 1 | allowed."""
MAX_INCLINATION_DEG = 20.0
"""Largest angle of a wall from vertical (of the normal from horizontal) that is supported."""
PARALLEL_TOLERANCE = 1e-6
"""Smallest |tangent part orthogonal to the normal| / |tangent|."""
CONTACT_KEYS = ("torsional_friction", "rolling_friction", "solref", "solimp", "solreffriction")
"""The per-surface contact parameters (each optional; the world's ``contact`` value otherwise)."""


@dataclass(frozen=True)
class SurfaceParams:
    """One planar surface: its point, frame, friction, face size and contact overrides."""

    name: str
    """Its key in world.surfaces."""
    point_m: tuple[float, float, float]
    """A point on the face in F_W (m): the origin of surface-frame tasks."""
    R_S: tuple[float, ...]
    """R_world_surface, row-major (9); columns x_S, y_S (the normal, into the surface), z_S in F_W."""
    friction: float
    """Coulomb coefficient mu of the tip on it."""
    extent_m: tuple[float, float]
    """Face size along x_S and z_S (m)."""
    contact: tuple[tuple[str, object], ...]
    """(key of :data:`CONTACT_KEYS`, value) overrides of the world's contact settings."""

    @property
    def R_world_surface(self) -> np.ndarray:
        """(3, 3) R_S."""
        return np.array(self.R_S, dtype=float).reshape(3, 3)

    @property
    def is_identity(self) -> bool:
        """R_S = I exactly (then the transforms skip the rotation)."""
        return self.R_S == (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)

    @property
    def normal_world(self) -> np.ndarray:
        """y_S in F_W (3,)."""
        return self.R_world_surface[:, 1].copy()

    @property
    def heading_rad(self) -> float:
        """Yaw of x_S about z_W (rad): atan2(x_S,y, x_S,x); 0 for the thesis wall."""
        R = self.R_world_surface
        return math.atan2(R[1, 0], R[0, 0])

    @property
    def inclination_deg(self) -> float:
        """Angle of the face from vertical (deg, > 0 when the normal points down into it)."""
        return math.degrees(math.asin(max(-1.0, min(1.0, -self.R_S[7]))))

    def contact_value(self, key: str, default):
        """This surface's contact parameter ``key`` (of :data:`CONTACT_KEYS`), else ``default``."""
        return dict(self.contact).get(key, default)

    def point_to_world(self, p_surface) -> np.ndarray:
        """p_W = point + R_S p_S (m), (3,) -> (3,)."""
        p = np.asarray(p_surface, dtype=float)
        if self.is_identity:
            return np.asarray(self.point_m, dtype=float) + p
        return np.asarray(self.point_m, dtype=float) + self.R_world_surface @ p

    def vector_to_world(self, v_surface) -> np.ndarray:
        """v_W = R_S v_S, (3,) -> (3,) (a copy when R_S = I)."""
        v = np.array(v_surface, dtype=float)
        return v if self.is_identity else self.R_world_surface @ v

    def vector_to_surface(self, v_world) -> np.ndarray:
        """v_S = R_S^T v_W, (..., 3) -> (..., 3) (a copy when R_S = I)."""
        v = np.array(v_world, dtype=float)
        return v if self.is_identity else v @ self.R_world_surface

    def normal_distance(self, p_world) -> np.ndarray:
        """Signed distance along y_S of points (..., 3) in F_W from the face (m; > 0 beyond it)."""
        d = np.asarray(p_world, dtype=float) - np.asarray(self.point_m, dtype=float)
        return d[..., 1] if self.is_identity else d @ self.R_world_surface[:, 1]


def surface_frame(normal, tangent, name: str, source: str) -> tuple[float, ...]:
    """R_S row-major (9) from ``normal`` (y_S) and ``tangent`` (fixes x_S); ConfigError naming
    ``world.surfaces.<name>.normal`` / ``.tangent`` when they cannot define a frame."""
    key = f"world.surfaces.{name}"
    n = np.asarray(normal, dtype=float)
    t = np.asarray(tangent, dtype=float)
    norm = math.sqrt(float(n @ n))
    if not abs(norm - 1.0) <= UNIT_TOLERANCE:
        raise ConfigError(source, f"{key}.normal", list(normal), f"a unit vector (|n| = 1 within {UNIT_TOLERANCE:g}, "
                                                                  f"got |n| = {norm:.6g})")
    y = n / norm
    if abs(y[2]) > math.sin(math.radians(MAX_INCLINATION_DEG)) + 1e-12:
        raise ConfigError(source, f"{key}.normal", list(normal),
                          f"a wall at most {MAX_INCLINATION_DEG:g} deg from vertical "
                          f"(got {math.degrees(math.asin(min(1.0, abs(y[2])))):.3g} deg)")
    x = t - float(t @ y) * y
    tn, xn = math.sqrt(float(t @ t)), math.sqrt(float(x @ x))
    if not (tn > 0.0 and xn > PARALLEL_TOLERANCE * tn):
        raise ConfigError(source, f"{key}.tangent", list(tangent), "a non-zero direction not parallel to the normal")
    x = x / xn
    z = np.cross(x, y)
    R = np.column_stack((x, y, z))
    if np.array_equal(R, np.eye(3)):
        R = np.eye(3)
    return tuple(float(v) + 0.0 for v in R.ravel())  # + 0.0: no negative zeros


def surface_from_values(name: str, v: Mapping, source: str) -> SurfaceParams:
    """The surface ``name`` from the validated flat values ``v`` (keys ``world.surfaces.<name>.*`` and
    ``world.default_extent``, the face size of a surface without ``extent``)."""
    key = f"world.surfaces.{name}"
    R_S = surface_frame(v[f"{key}.normal"], v[f"{key}.tangent"], name, source)
    contact = tuple((k, _plain(v[f"{key}.contact.{k}"])) for k in CONTACT_KEYS if f"{key}.contact.{k}" in v)
    extent = v.get(f"{key}.extent", v["world.default_extent"])
    return SurfaceParams(name=name, point_m=tuple(float(x) for x in v[f"{key}.point"]),  # type: ignore[arg-type]
                         R_S=R_S, friction=float(v[f"{key}.friction"]),
                         extent_m=(float(extent[0]), float(extent[1])), contact=contact)


def surface_names(v: Mapping) -> list[str]:
    """The NAMEs of world.surfaces.NAME.* among the flat keys of ``v``, in order."""
    out: list[str] = []
    for k in v:
        parts = k.split(".")
        if len(parts) > 3 and parts[:2] == ["world", "surfaces"] and parts[2] not in out:
            out.append(parts[2])
    return out


def _plain(x):
    return tuple(float(e) for e in x) if isinstance(x, (list, tuple)) else float(x)
