"""Emissive meshes as area lights (pure data: arrays the lighting kernels read).

A small bright emitter -- the Cornell box's ceiling lamp, a window pane, a neon strip -- is the worst case
for voxel GI: as a handful of emissive voxels it becomes an isotropic blob one voxel thick, its direct
light reaches the probes only through their ray count (a 13 x 10 cm lamp seen from 50 cm covers ~1/40 of
the sphere: ~25 of 1,024 rays), and the probes' trilinear filter spreads its steep near-field falloff over
a probe cell. So clipgi treats emissive triangles like the sun: their DIRECT light is computed per point
(clipgi.trace.area_light: the exact polygon irradiance times a voxel shadow-ray visibility), and only what
they light travels through the voxels and probes. Their emission is then left out of the voxels and the
g-buffer feedback, so it is counted once.

Which emitters: every emissive triangle of every placed mesh, when there are at most
``config.area_light_max_triangles`` of them (each costs shadow rays at every lit point); a scene with more
keeps ALL its emission in the voxels (the seed's behaviour), so no light is counted twice or lost --
``AreaLights.reason`` says which happened.

Emission is one-sided, on the front face (counter-clockwise winding; oriented to agree with the vertex
normals when the mesh has them), as Mitsuba's and pbrt's area emitters.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .mesh import normal_matrix

MIN_AREA = 1e-12  # m^2: degenerate emissive triangles are dropped


@dataclass(frozen=True)
class AreaLights:
    """T emissive triangles in world space."""

    vertices: np.ndarray  # (T, 3, 3) float64 world positions
    normal: np.ndarray  # (T, 3) float64 unit normal of the emitting side
    radiance: np.ndarray  # (T, 3) float64 emitted radiance W/(m^2 sr)
    area: np.ndarray  # (T,) float64 m^2
    reason: str = ""  # why the scene has no analytic area lights (empty when it has some)

    @property
    def count(self) -> int:
        return len(self.area)

    @property
    def power(self) -> np.ndarray:
        """Emitted flux (3,) in W: pi L A summed (Lambertian one-sided emitters)."""
        return np.pi * (self.radiance * self.area[:, None]).sum(axis=0)

    def __repr__(self) -> str:
        return f"AreaLights({self.count} triangles{', ' + self.reason if self.reason else ''})"


def no_area_lights(reason: str = "") -> AreaLights:
    return AreaLights(np.zeros((0, 3, 3)), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), reason)


def area_lights(scene, max_triangles: int) -> AreaLights:
    """The scene's emissive triangles as AreaLights, or none (with the reason) when there are more than
    ``max_triangles`` of them (or none at all)."""
    items = [d for d in scene.draw_items() if d.mesh.material.is_emissive and d.mesh.triangle_count]
    total = sum(d.mesh.triangle_count for d in items)
    if total == 0:
        return no_area_lights("no emissive meshes")
    if total > int(max_triangles):
        return no_area_lights(f"{total} emissive triangles > area_light_max_triangles={int(max_triangles)}: "
                              "emission stays in the voxels")
    verts, normals, rads = [], [], []
    for d in items:
        m = np.asarray(d.world_from_object, np.float64)
        p = d.mesh.vertices.astype(np.float64) @ m[:3, :3].T + m[:3, 3]
        f = d.mesh.faces
        tri = p[f]  # (M, 3, 3)
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        if d.mesh.normals is not None:  # the front is where the shading normals point
            nm = normal_matrix(m[:3, :3])  # the inverse transpose (up to a positive factor), also when singular
            vn = (d.mesh.normals.astype(np.float64) @ nm.T)[f].sum(axis=1)
            flip = np.einsum("ij,ij->i", n, vn) < 0.0
            n[flip] *= -1.0
            tri[flip] = tri[flip][:, ::-1]
        verts.append(tri)
        normals.append(n)
        rads.append(np.broadcast_to(np.asarray(d.mesh.material.emission, np.float64), (len(f), 3)))
    tri, n, rad = np.concatenate(verts), np.concatenate(normals), np.concatenate(rads)
    twice_area = np.linalg.norm(n, axis=1)
    keep = twice_area > 2.0 * MIN_AREA
    n = n[keep] / twice_area[keep, None]
    return AreaLights(np.ascontiguousarray(tri[keep]), np.ascontiguousarray(n), np.ascontiguousarray(rad[keep]),
                      np.ascontiguousarray(0.5 * twice_area[keep]))
