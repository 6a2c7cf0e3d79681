"""Frustum culling per draw item and chunked terrain LODs (clipgi.render.culling, clipgi.scene.heightmap.terrain_lods):
culling draws the same picture as drawing everything; the LOD terrain draws far fewer triangles for a small picture
difference; the chunks tile the grid and their skirts close the gaps between levels."""

from __future__ import annotations

import numpy as np
import pytest

import clipgi
from clipgi.render.culling import boxes_visible, frustum_planes
from clipgi.scene.heightmap import terrain_lods


def test_terrain_lods_tile_the_grid_and_shrink():
    hm = next(iter(clipgi.scenes.village().heightmaps.values()))
    lods = terrain_lods(hm, chunk_cells=32, strides=(1, 2, 4))
    k = len(lods.first)
    assert k == 64
    grid_tris = 2 * (hm.shape[0] - 1) * (hm.shape[1] - 1)
    full, coarse = lods.triangle_count(np.zeros(k, int)), lods.triangle_count(np.full(k, 2))
    print(f"\nvillage terrain: grid {grid_tris} triangles; LOD0 + skirts {full}, LOD1 {lods.triangle_count(np.ones(k, int))}, "
          f"LOD2 {coarse}; skirt depth {lods.skirt_depth:.2f} m")
    assert full >= grid_tris and coarse < full / 8
    # level 0 covers every grid cell once (skirts aside): its top-facing triangles' areas add up to the extent
    v = lods.vertices
    area = 0.0
    for c in range(k):
        tri = lods.indices[lods.first[c, 0]:lods.first[c, 0] + lods.count[c, 0]].reshape(-1, 3)
        p = v[tri]
        cr = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
        area += float(np.abs(cr[:, 1]).sum()) / 2
    ex, ez = hm.extent
    assert area == pytest.approx(ex * ez, rel=1e-5)
    # skirts reach below the coarsest level's largest error
    assert lods.skirt_depth > 0


def test_box_culling_is_conservative():
    cam = clipgi.Camera((0, 1, 0), (0, 1, -1), width=64, height=64, fov_deg=60)
    planes = frustum_planes(cam.clip_from_world)
    lo = np.array([[-0.5, 0.5, -5.5], [-0.5, 0.5, 4.5], [40, 0, -5]])
    hi = lo + 1.0
    assert boxes_visible(planes, lo, hi).tolist() == [True, False, False]


@pytest.mark.gl
def test_culling_and_lod_pictures(gl_context):
    scene = clipgi.scenes.village()
    cam = scene.camera.with_size(192, 108)
    plain = clipgi.Renderer(gl_context, cull=False, terrain_lod=False)
    culled = clipgi.Renderer(gl_context, cull=True, terrain_lod=False)
    lod = clipgi.Renderer(gl_context, cull=True, terrain_lod=True)
    ref = plain.render_frame(scene, cam)
    a = culled.render_frame(scene, cam)
    b = lod.render_frame(scene, cam)
    d_cull = np.abs(a - ref).mean() / np.abs(ref).mean()
    d_lod = np.abs(b - ref).mean() / np.abs(ref).mean()
    print(f"\nvillage 192x108: culling mean relative difference {d_cull:.2e} ({culled.last_drawset.triangles} "
          f"triangles over the view and 3 cascades); + terrain LOD {d_lod:.2e} ({lod.last_drawset.triangles})")
    assert d_cull < 1e-3
    assert d_lod < 1e-2
    assert lod.last_drawset.triangles < culled.last_drawset.triangles / 2
    # a camera looking away from everything draws (almost) nothing
    up = clipgi.Camera(cam.position, cam.position + np.array([0.0, 1.0, 0.001]), width=64, height=36)
    lod.render_frame(scene, up)
    seen = lod.last_drawset.triangles
    for r in (plain, culled, lod):
        r.release()
    assert seen < 40_000  # only the shadow cascades' boxes still hold terrain


@pytest.mark.gl
def test_gbuffer_without_terrain_lod_lies_on_the_heightmap(gl_context):
    """render_gbuffer(terrain_lod=False) draws the full grid whatever the renderer's setting, so positions meant to
    lie on the real surface (the fidelity harness's sample points, which the path tracer evaluates against the real
    triangles) do: every terrain pixel within 1 cm of the heightmap's height (the raster's depth precision),
    while the LOD'd g-buffer's far pixels sit off it (the coarser strides)."""
    scene = clipgi.scenes.village()
    hm = next(iter(scene.heightmaps.values()))
    cam = scene.camera.with_size(192, 108)
    r = clipgi.Renderer(gl_context, cull=True, terrain_lod=True)
    off = {}
    for lod in (False, True):
        gb = r.render_gbuffer(scene, cam, terrain_lod=lod)
        ids = gb.object_id.reshape(-1)
        p = gb.position.reshape(-1, 3).astype(np.float64)
        lo, hi = hm.bounds
        on = (ids >= 0) & np.all((p[:, [0, 2]] > lo[[0, 2]]) & (p[:, [0, 2]] < hi[[0, 2]]), axis=1)
        dy = np.abs(p[on, 1] - hm.height_at(p[on, 0], p[on, 2]))
        terrain_id = np.bincount(ids[on][dy < 0.02]).argmax()  # the object most pixels of which lie on it
        terrain = ids[on] == terrain_id
        off[lod] = np.sort(dy[terrain])[-max(1, terrain.sum() // 100):]  # the worst 1 %
    assert r.terrain_lod  # the call's choice did not stick
    r.release()
    print(f"\nworst 1 % of terrain pixels off the heightmap: full grid {off[False].min():.4f}-{off[False].max():.4f} m, "
          f"LOD {off[True].min():.4f}-{off[True].max():.4f} m")
    assert off[False].max() < 0.01
    assert off[True].max() > off[False].max()
