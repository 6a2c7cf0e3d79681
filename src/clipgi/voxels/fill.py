"""Filling the voxel scene: newly exposed slabs, scene edits, light changes (seed: "Initial scene fill").

    fill_slabs(volume, scene, slabs, args)      clear + voxelize meshes and heightmaps + light (after ALL the
                                                frame's slabs are voxelized, so shadow rays see them all)
    revoxelize_box(volume, scene, box, args)    a scene edit: every cascade's cells touching the box (+1 cell)
                                                are cleared and rebuilt from the current scene
    revoxelize_changes(volume, scene, since, args)   the same for every geometry change since a revision
                                                (with shadow_reach: and the voxels in its sun shadow)
    light_slabs(volume, slabs, args, surfaces)  light slabs fill_slabs voxelized again (it returned their
                                                albedo and normals; the volume stores neither)

``args`` is a clipgi.voxels.lighting.LightingArgs (``lighting_args(scene, config, irradiance, sky_cube)``).
The scene's triangle caches live in a SceneGeometry kept per scene (``scene_geometry``), or pass your own.
"""

from __future__ import annotations

import weakref

import numpy as np

from .._jit import jit
from ..clipmap import Slab, wrap
from ..packing import ALBEDO_NO_FACE, cell_dither, encode_albedo_dither
from .geometry import SceneGeometry
from .heightmap_fill import fill_heightmap
from .lighting import LightingArgs, add_emission, light_box  # noqa: F401  (re-exported)
from .voxelize import finalize, voxelize
from .windows import clear_window_voxels

_GEOMETRY: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
BOX_MARGIN_CELLS = 1  # revoxelize one more cell around an edited box (conservative voxels reach that far)


def scene_geometry(scene, config) -> SceneGeometry:
    """The SceneGeometry cache of a scene (created on first use, dropped with the scene)."""
    g = _GEOMETRY.get(scene)
    if g is None:
        g = SceneGeometry(scene, config.voxel_texture_max_size, config.voxel_geometry_cache_triangles)
        _GEOMETRY[scene] = g
    return g


@jit
def store_slab_kernel(coverage, lo, c, alpha, radiance, res):
    """Write a voxelized slab into cascade c's storage: alpha = coverage as uint8 (any coverage > 0 at least
    1), radiance 0 (lit afterwards), world cell lo + (i, j, k) at storage (lo + (i, j, k)) mod res. One pass
    instead of NumPy's clear, rint / where and two np.ix_ writes (~0.5 ms of a 16 k-voxel slab)."""
    for i in range(coverage.shape[0]):
        qx = wrap(lo[0] + i, res[0])
        for j in range(coverage.shape[1]):
            qy = wrap(lo[1] + j, res[1])
            for k in range(coverage.shape[2]):
                qz = wrap(lo[2] + k, res[2])
                a = coverage[i, j, k]
                alpha[c, qx, qy, qz] = 0 if not a > 0.0 else max(min(round(a * 255.0), 255), 1)
                radiance[c, qx, qy, qz] = 0


@jit
def store_albedo_kernel(albedo, coverage, lo, c, albedo_out, res):
    """Write a voxelized slab's albedo (sx, sy, sz, 3) into cascade c's 16-bit albedo storage (0 where no
    coverage; plain voxels: the lighting marks the sheets, clipgi.voxels.lighting), world cell lo + (i, j, k) at storage (lo + (i, j, k)) mod res (config.bounce_at_hit). Rounded with a fixed
    dither per cell (cell_dither): a wall of one albedo then stores it unbiased on average over its voxels.
    Rounded to nearest, the Cornell box's white 0.735 stored 0.759 in red and blue everywhere (+3 %), which
    its many bounces multiply (mean irradiance ratio to Mitsuba 1.04)."""
    for i in range(albedo.shape[0]):
        qx = wrap(lo[0] + i, res[0])
        for j in range(albedo.shape[1]):
            qy = wrap(lo[1] + j, res[1])
            for k in range(albedo.shape[2]):
                qz = wrap(lo[2] + k, res[2])
                if coverage[i, j, k] > 0.0:
                    u = cell_dither(c, lo[0] + i, lo[1] + j, lo[2] + k)
                    albedo_out[c, qx, qy, qz] = encode_albedo_dither(albedo[i, j, k, 0], albedo[i, j, k, 1],
                                                                     albedo[i, j, k, 2], ALBEDO_NO_FACE, u)
                else:
                    albedo_out[c, qx, qy, qz] = 0


def voxelize_slab(volume, scene, slab: Slab, geometry: SceneGeometry, emissive: bool = True):
    """Clear a slab and write its voxels' alpha (radiance 0) and, when ``emissive``, its emissive voxels to
    the table (False: the scene's emitters are area lights, lit analytically instead). Voxels whose centres
    lie inside a window volume stay empty (clipgi.voxels.windows).
    Returns the per-voxel (albedo, normals), float32 (sx, sy, sz, 3) each, for lighting."""
    volume.clear(slab, zero=False)  # store_slab_kernel below writes every voxel of it
    c = slab.cascade
    h = float(volume.clipmap.cell_sizes[c])
    lo, hi = volume.world_box(slab)
    eps = 1e-6 * h
    tris = geometry.gather(lo - eps, hi + eps)
    buffers = voxelize(tris, h, slab.lo, slab.hi, cascade=c)
    for hm in scene.heightmaps.values():
        fill_heightmap(hm, buffers, scene.surface_params)
    alpha, albedo, emission, normal = finalize(buffers)
    if scene.window_volumes:  # seed: windows "won't be filled with voxels ever"
        planes, spans = scene.window_planes()
        clear_window_voxels(alpha, emission, albedo, normal, slab.lo, h, planes, spans, scene.window_boxes())
    volume.check_slab_size(slab)
    store_slab_kernel(alpha, np.asarray(slab.lo, np.int64), c, volume.alpha, volume.radiance,
                      volume.clipmap.resolution)
    if volume.has_albedo:
        store_albedo_kernel(albedo, alpha, np.asarray(slab.lo, np.int64), c, volume.albedo, volume.clipmap.resolution)
    # the largest channel, as two elementwise maxima: numpy's reduction over a length-3 last axis took 0.6 ms
    # of a 16 k-voxel slab (the background refresh at low), more than voxelizing it
    em = np.argwhere(np.maximum(np.maximum(emission[..., 0], emission[..., 1]), emission[..., 2]) > 0.0)
    if len(em) and emissive:
        cells = np.concatenate([np.full((len(em), 1), c, np.int64), em + np.asarray(slab.lo, np.int64)], axis=1)
        volume.add_emissive(cells, emission[em[:, 0], em[:, 1], em[:, 2]])
    return albedo, normal


def fill_slabs(volume, scene, slabs, args: LightingArgs, geometry: SceneGeometry | None = None,
               keep_surfaces: bool = False) -> list | None:
    """Voxelize every slab of the frame, then light them all (shadow rays see every new voxel).
    ``keep_surfaces``: return each slab's (albedo, normals) for ``light_slabs``."""
    if not isinstance(args, LightingArgs):
        raise ValueError("args must be a LightingArgs (clipgi.voxels.lighting.lighting_args)")  # noqa: TRY004
    geometry = geometry or scene_geometry(scene, volume.config)
    volume.drop_emissive_outside()
    slabs = list(slabs)
    emissive = args.area_v.shape[0] == 0  # area lights' emission is direct light, not voxel radiance
    surfaces = [voxelize_slab(volume, scene, s, geometry, emissive) for s in slabs]
    light_slabs(volume, slabs, args, surfaces)
    return surfaces if keep_surfaces else None


def light_slabs(volume, slabs, args: LightingArgs, surfaces) -> None:
    """Light slabs that fill_slabs voxelized (the same voxels since) with the (albedo, normals) it returned for
    each: what re-voxelizing them would give, without voxelizing (the teleport's second pass)."""
    slabs = list(slabs)
    if len(surfaces) != len(slabs):
        raise ValueError(f"one (albedo, normals) per slab: {len(slabs)} slabs, {len(surfaces)} given")
    for s, (albedo, normals) in zip(slabs, surfaces):
        light_box(volume, s.cascade, s.lo, s.hi, args, albedo, normals=normals)


def box_slabs(volume, box) -> list[Slab]:
    """Per cascade, the cells touching the world box (lo, hi) plus a margin, clamped to the cascade."""
    lo = np.asarray(box[0], np.float64).reshape(3)
    hi = np.asarray(box[1], np.float64).reshape(3)
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise ValueError("box must be finite (lo, hi) world points")
    out = []
    res = volume.resolution
    for c in range(volume.cascades):
        h = volume.clipmap.cell_sizes[c]
        o = volume.clipmap.origins[c]
        clo = np.maximum(np.floor(lo / h).astype(np.int64) - BOX_MARGIN_CELLS, o)
        chi = np.minimum(np.floor(hi / h).astype(np.int64) + 1 + BOX_MARGIN_CELLS, o + res)
        if np.all(chi > clo):
            out.append(Slab(c, tuple(clo.tolist()), tuple(chi.tolist())))
    return out


def revoxelize_box(volume, scene, box, args: LightingArgs, geometry: SceneGeometry | None = None) -> list[Slab]:
    """Rebuild the voxels touching a world box from the current scene (a removed wall disappears, an added one
    appears). Returns the slabs rebuilt. Light on voxels outside the box (shadows the edit casts or removes
    there) is left to the g-buffer feedback and the next relight."""
    slabs = box_slabs(volume, box)
    fill_slabs(volume, scene, slabs, args, geometry)
    return slabs


def shadow_box(box, sun_dir, floor_y: float, reach: float):
    """The world AABB (lo, hi) whose sunlight an edit of ``box`` may change: the box swept away from the sun
    (``sun_dir``, unit, toward the sun) until its top reaches ``floor_y`` (the scene's lowest point), at most
    ``reach`` metres. A removed wall lets the sun onto the floor behind it, a built one shadows it: those voxels
    hold direct light from their fill and must be lit again. The box itself when the sun is at or below the
    horizon, or ``reach`` <= 0."""
    lo = np.asarray(box[0], np.float64).reshape(3)
    hi = np.asarray(box[1], np.float64).reshape(3)
    d = np.asarray(sun_dir, np.float64).reshape(3)
    if not (reach > 0.0 and d[1] > 1e-6 and np.all(np.isfinite(d))):
        return lo.copy(), hi.copy()
    t = min(float(reach), max(0.0, (hi[1] - float(floor_y)) / d[1]))
    shift = -d * t
    return np.minimum(lo, lo + shift), np.maximum(hi, hi + shift)


def edit_boxes(scene, changes, sun_dir, reach: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """The boxes to re-voxelize for the geometry changes in ``changes``: each change's box with its sun shadow
    (shadow_box, ``reach`` metres at most; the scene has no sun or the sun is down: the boxes only)."""
    floor_y = float(scene.bounds[0][1])
    return [shadow_box(ch.bounds, sun_dir, floor_y, reach) for ch in changes
            if ch.kind == "geometry" and ch.bounds is not None]


def revoxelize_changes(volume, scene, since_revision: int, args: LightingArgs,
                       geometry: SceneGeometry | None = None, shadow_reach: float = 0.0) -> list[Slab]:
    """revoxelize_box for every geometry change recorded after ``since_revision`` (scene.changes_since), in
    every cascade; ``shadow_reach`` > 0: each box grown by its sun shadow (edit_boxes)."""
    slabs = []
    sun_dir = args.sun_dir if np.any(np.asarray(args.sun_irradiance) > 0.0) else np.zeros(3)
    for box in edit_boxes(scene, scene.changes_since(since_revision), sun_dir, shadow_reach):
        slabs += box_slabs(volume, box)
    if slabs:
        fill_slabs(volume, scene, slabs, args, geometry)
    return slabs
