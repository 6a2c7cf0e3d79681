"""``clipgi.GI``: the whole system of the seed, one frame at a time.

    gi = clipgi.GI(scene, quality="medium", seed=0)
    for frame in range(60):
        gi.update(camera)                    # one frame of GI work (renders its own g-buffer if none given)
    image = gi.render(camera)                # direct + indirect, linear radiance
    E = gi.irradiance(points, normals)       # sky + bounced light in W/m^2 (no direct sun / punctual)

The passes of ``update`` (seed: "Performance breakdown"):

1. **movement** -- scroll the voxel and probe clipmaps with the camera; fill the newly exposed voxel slabs
   from the meshes and heightmaps and light them at once; new probes copy from the coarser cascade and trace
   64 rays. Scene edits since the last frame are re-voxelized; a light / sky change relights the voxels and
   resets probe weights. A jump farther than a cascade runs the two-pass **teleport** init instead.
2. **scene feedback** -- random g-buffer pixels are relit (albedo x (direct + irradiance) + emission) and
   blended into their voxels: multiple bounces, and walls thinner than two voxels repaired.
3. **irradiance update** -- probes chosen stochastically by visibility and convergence trace rays through
   the voxels in three queues (never computed / scene-intersecting / free space).
4. **lighting** (in ``render``) -- per pixel irradiance from the volume, added to the direct light.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from .config import PRESETS, GIConfig, preset
from .errors import InputTypeError
from .gbuffer import GBuffer
from .probes import IrradianceVolume
from .probes.sampling import irradiance_at
from .scene.camera import Camera
from .scene.scene import Scene
from .trace.sky import sky_arrays
from .validation import check_choice, check_int, check_type
from .voxels.volume import VoxelVolume

# the exact-shadow occluder holds the coarsest voxel cascade's box grown by this share of its size on each side: the
# world drive at low rebuilt it at every scroll of that cascade (movement median 22 -> 42 ms with exact voxel sun)
OCCLUDER_MARGIN = 0.25
OCCLUDER_BYTES_PER_TRIANGLE = 36  # three float32 vertices (memory_table)
TELEPORT_CHUNK = 65536  # probes per trace call during a teleport (bounds the temporary buffers)
LIGHT_LEVEL_FLOOR = 1e-4  # W/m^2: GI._rescale_probes' ratio of two dark light levels stays near 1
RESCALE_MAX = 1024.0  # GI._rescale_probes scales by at most this factor either way per change
SHELTER_TRANSMITTANCE = 0.5  # voxel columns up and down that each let through less: under cover (GI._under_cover)
SHELTER_START = 1e-6  # m: a segment this short tells the transmittance of the probe centre's own voxel
EDIT_LIST_MAX = 32768  # probes an edit re-traces (GI._edit_probes): 1 MiB of ids at most, finest cascade first
BACKGROUND_LIST_MAX = 16384  # background refresh: probes listed per pass (64 KB at most, in the 31 MiB budget)
PASSES = ("movement", "feedback", "irradiance_update", "lighting", "gbuffer")


@dataclass
class FrameStats:
    """What the last ``update`` (and ``render``) did. Times in milliseconds."""

    frame: int = 0
    ms: dict = field(default_factory=lambda: {p: 0.0 for p in PASSES})
    probes: dict = field(default_factory=dict)  # queue name -> probes traced this frame
    rays: int = 0  # probe rays traced this frame (queues + new-probe init)
    voxel_slabs: int = 0
    voxels_filled: int = 0
    voxels_refilled: int = 0  # re-voxelized this frame after a light change (spread over frames)
    voxels_refreshed: int = 0  # re-voxelized this frame by the background refresh (config.background_voxel_slabs)
    probes_initialized: int = 0
    feedback_samples: int = 0
    teleported: bool = False
    relit: bool = False
    edits: int = 0  # geometry changes picked up this frame
    voxels_edited: int = 0  # voxels re-voxelized for them (every cascade, config.edit_shadow_reach)
    probes_unsettled: int = 0  # probes sent to the initial (fast) queue for them (GI._unsettle_probes)
    # for debug views (the viewer): per queue the (N, 4) storage ids (cascade, sx, sy, sz) of the probes traced
    # this frame, and the world positions (N, 3) float32 of this frame's feedback samples; not in as_dict
    traced: dict = field(default_factory=dict)
    feedback_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.float32))

    @property
    def update_ms(self) -> float:
        return sum(self.ms[p] for p in ("movement", "feedback", "irradiance_update"))

    def as_dict(self) -> dict:
        return {"frame": self.frame, "ms": dict(self.ms), "update_ms": self.update_ms, "probes": dict(self.probes),
                "rays": self.rays, "voxel_slabs": self.voxel_slabs, "voxels_filled": self.voxels_filled,
                "voxels_refilled": self.voxels_refilled, "voxels_refreshed": self.voxels_refreshed,
                "probes_initialized": self.probes_initialized, "feedback_samples": self.feedback_samples,
                "teleported": self.teleported, "relit": self.relit, "edits": self.edits,
                "voxels_edited": self.voxels_edited, "probes_unsettled": self.probes_unsettled}


class GI:
    """Dynamic global illumination for a :class:`clipgi.Scene` (see the module docstring).

    quality: "low", "medium" or "high" (clipgi.config presets); overrides: any GIConfig field, e.g.
    ``GI(scene, "medium", voxel_cell_size=0.01, probe_cell_size=0.02, feedback=False)``.
    renderer: a clipgi.Renderer to share (one is created on first need otherwise, as config.render_backend says:
    OpenGL, or the CPU ray-cast g-buffer where there is none).
    async_update: run the GI update in a worker thread at its own rate (clipgi.async_update); ``update``
    then only hands over the frame and installs the newest finished state. ``close()`` or ``with`` ends it.
    """

    def __init__(self, scene: Scene, quality: str = "medium", seed: int = 0, *, renderer=None,
                 async_update: bool = False, **overrides):
        check_type(scene, "scene", Scene, "a clipgi.Scene")
        check_choice(quality, "quality", PRESETS)
        if seed is not None:
            seed = check_int(seed, "seed", lo=0)
        if renderer is not None and not hasattr(renderer, "render_gbuffer"):
            raise InputTypeError(f"renderer must be a clipgi.Renderer or None, got {type(renderer).__name__}")
        self.config: GIConfig = preset(quality, **overrides)
        self.quality = quality
        self.scene = scene
        self.voxels = VoxelVolume(self.config)
        self.probes = IrradianceVolume(self.config)
        self.rng = np.random.default_rng(seed)
        self._renderer = renderer
        from .probes.selection import SelectionState

        self._selection = SelectionState()
        self._revision = scene.revision
        self._sky_map, self._sky_cube = sky_arrays(scene.sky)
        self._last_position: np.ndarray | None = None
        self._refill: list = []  # voxel slabs still to re-voxelize after a light change
        # background refresh: cascade-0 probes to visit (the first _bg_len of a buffer of fixed size, so the GI's
        # memory in bytes never changes along a path: the 64 km² world's drive), and the cursors
        self._bg_list = np.zeros(BACKGROUND_LIST_MAX, np.uint32)
        self._bg_len = 0
        self._bg_probe = 0
        self._bg_pass = 0
        self._bg_chunk = 0
        self._edit_ids = np.zeros((0, 4), np.int64)  # probes an edit unsettled, re-traced config.edit_retrace_passes
        self._edit_cursor = 0  # times (GI._edit_probes)
        self._material_retrace = False  # a material change waits for its voxel refill, then re-traces (GI._move)
        self._edit_passes = 0
        self._edit_open_left = False  # the list still holds probes open to the sky (dropped after its first pass)
        self._light_changed = False  # a light change waits for the frame's depth (GI._light_change_probes)
        self._light_list_running = False  # the edit re-trace list holds a light change's probes
        self._level = None  # the light level the probes hold (GI._rescale_probes), set at the teleport
        self._edit_order_pending = False  # an edit's list waits for the frame's view to be ordered (GI.update)
        self._area = None  # AreaLights, cached per scene revision
        self._area_revision = -1
        self._occluder = None  # TriangleOccluder for exact area-light shadows, and the (revision, box) it holds
        self._occluder_key = None
        self._embree_why = None  # why exact shadow rays cannot run here ("" : they can), asked once
        self._gpu_tex = None  # IrradianceTextures of the "gpu" frame pipeline, made on first need
        self.stats = FrameStats()
        self.frame = 0
        self._async = None
        if async_update:
            from .async_update import AsyncUpdater

            self._async = AsyncUpdater(self, seed, overrides)

    # -- helpers --------------------------------------------------------------------------------------
    @property
    def renderer(self):
        if self._renderer is None:
            from .render import Renderer

            self._renderer = Renderer(backend=self.config.render_backend)
        return self._renderer

    @property
    def area_lights(self):
        """The scene's emissive triangles lit as area lights (clipgi.scene.area_lights; empty, with the
        reason, when the scene has none or more than config.area_light_max_triangles)."""
        if self._area is None or self._area_revision != self.scene.revision:
            from .scene.area_lights import area_lights

            self._area = area_lights(self.scene, self.config.area_light_max_triangles)
            self._area_revision = self.scene.revision
        return self._area

    def _triangle_occluder(self):
        """The scene's triangles inside the coarsest voxel cascade's box grown by OCCLUDER_MARGIN on each side, for
        exact shadow rays and hits (rebuilt after an edit, or when that cascade's box leaves the grown one)."""
        from .trace.embree import TriangleOccluder
        from .voxels.fill import scene_geometry

        cm = self.voxels.clipmap
        lo, hi = cm.bounds(cm.cascades - 1)
        held = self._occluder_key
        if (self._occluder is None or held[0] != self.scene.revision or np.any(lo < held[1])
                or np.any(hi > held[2])):
            grow = OCCLUDER_MARGIN * (hi - lo)  # so that a moving camera rebuilds it every few scrolls, not each
            lo, hi = lo - grow, hi + grow
            tris = scene_geometry(self.scene, self.config).gather(lo, hi, include_heightmaps=True).vertices
            if self._occluder is not None:
                self._occluder.close()
            self._occluder, self._occluder_key = TriangleOccluder(tris), (self.scene.revision, lo, hi)
        return self._occluder

    def _probe_triangles(self):
        """What probe rays hit: the TriangleOccluder in exact-hit mode (config.trace "triangles"), else None
        (the voxels)."""
        return self._triangle_occluder() if self.config.trace == "triangles" else None

    def _area_direct(self, points, normals) -> np.ndarray:
        """Direct area-light irradiance (N, 3) float64 at surface points (unit normals), shadowed as
        config.area_light_shadows says."""
        if self.area_lights.count == 0:
            return np.zeros((len(points), 3))
        if self.config.area_light_shadows == "triangles":
            from .trace.area_light import area_irradiance_exact

            return area_irradiance_exact(self.area_lights, points, normals, self._triangle_occluder(),
                                         self.config.area_light_shadow_rays, self.config.area_light_shadow_offset,
                                         float(self.voxels.clipmap.cell_sizes[0]))
        from .relight import surface_area_irradiance

        return surface_area_irradiance(self.voxels, self._lighting(indirect=False), points, normals)

    def _lighting(self, indirect: bool = True):
        """The voxel lighting's inputs; ``indirect``: with the irradiance volume's bounce -- never when the voxels
        keep direct light only and probe rays add the bounce at their hit (config.bounce_at_hit)."""
        from .voxels.lighting import lighting_args

        if indirect and not self.config.bounce_at_hit:
            args = lighting_args(self.scene, self.config, self.probes, self._sky_cube, area=self.area_lights)
        else:
            args = lighting_args(self.scene, self.config, area=self.area_lights)
        sun = np.any(args.sun_irradiance > 0.0)
        area = self.area_lights.count > 0
        sun = sun and self.config.voxel_sun_shadows == "triangles"
        area = area and self.config.voxel_area_light_shadows == "triangles"
        punctual = len(args.light_pos) > 0 and self.config.voxel_punctual_light_shadows == "triangles"
        if (sun or area or punctual) and self._embree_ok():
            occluder = self._triangle_occluder()
            if punctual:
                args = replace(args, punctual_occluder=occluder)
            if sun:
                args = replace(args, sun_occluder=occluder, sun_samples=int(self.config.voxel_sun_shadow_samples),
                               sun_closed_voxels=self.config.trace == "voxels")
            if area:
                args = replace(args, area_exact=(self.area_lights, occluder, int(self.config.area_light_shadow_rays),
                                                 float(self.config.area_light_shadow_offset),
                                                 float(self.voxels.clipmap.cell_sizes[0])))
        return args

    def _embree_ok(self) -> bool:
        """Can exact shadow rays run here (embreex importable)? Said once when not, and the voxels' are used."""
        if self._embree_why is None:
            from .trace.embree import embree_available

            self._embree_why = embree_available() or ""
            if self._embree_why:
                import warnings

                warnings.warn(f"clipgi: exact sun shadows at the voxels need Embree ({self._embree_why}); "
                              "using shadow rays through the voxels", stacklevel=3)
        return not self._embree_why

    @property
    def teleport_distance(self) -> float:
        if self.config.teleport_distance is not None:
            return float(self.config.teleport_distance)
        return float(self.voxels.clipmap.extent(0)[[0, 2]].min()) / 2

    # -- the frame ------------------------------------------------------------------------------------
    def update(self, camera: Camera, gbuffer: GBuffer | None = None) -> FrameStats:
        """One frame of GI work around ``camera``. ``gbuffer``: the frame's g-buffer from your renderer
        (a clipgi.GBuffer); None renders one at ``config.gbuffer_size`` with clipgi's renderer."""
        check_type(camera, "camera", Camera, "a clipgi.Camera")
        if gbuffer is not None and not isinstance(gbuffer, GBuffer) and not hasattr(gbuffer, "gather"):
            raise InputTypeError(f"gbuffer must be a clipgi.GBuffer or None, got {type(gbuffer).__name__}")
        if self._async is not None:
            return self._async.submit(camera, gbuffer)
        st = FrameStats(frame=self.frame)
        pos = camera.position

        t = time.perf_counter()
        jumped = (self._last_position is None
                  or float(np.linalg.norm(pos - self._last_position)) > self.teleport_distance)
        if jumped:
            self._teleport(pos, st)
        else:
            self._move(pos, st)
        self._last_position = pos.copy()
        st.ms["movement"] = (time.perf_counter() - t) * 1e3

        t = time.perf_counter()
        if gbuffer is None:
            w, h = self.config.gbuffer_size
            if self.config.frame_pipeline == "gpu":  # left on the GPU: depth and the feedback's pixels come back
                gbuffer = self.renderer.render_gbuffer_gpu(self.scene, camera.with_size(w, h))
            else:
                gbuffer = self.renderer.render_gbuffer(self.scene, camera.with_size(w, h))
        st.ms["gbuffer"] = (time.perf_counter() - t) * 1e3

        t = time.perf_counter()
        if self.config.feedback:
            st.feedback_samples, st.feedback_points = self._feedback(gbuffer)
        st.ms["feedback"] = (time.perf_counter() - t) * 1e3

        t = time.perf_counter()
        from .probes.frame import update_probes
        from .trace.voxel_march import occupied_bounds

        _, alpha, v_origins, _, v_res = self.voxels.kernel_args()
        occupied = occupied_bounds(alpha, v_origins, v_res)  # the voxels stay as they are until the next frame
        out = update_probes(self.probes, self.voxels, camera, gbuffer.depth, self._sky_map, self._sky_cube,
                            self.config, self.rng, self._selection, occupied, triangles=self._probe_triangles())
        st.probes = out["probes"]
        st.traced = out["traced"]
        st.rays += out["rays"]
        st.probes["background"] = self._background_probes(occupied)
        st.rays += st.probes["background"] * self.config.rays_initial
        if self._light_changed or self._edit_order_pending:
            from .probes.selection import candidate_map

            view = candidate_map(self.probes, self.voxels, camera, gbuffer.depth, self.config,
                                 self._selection.intersect)
            if self._edit_order_pending:
                self._edit_order_pending = False
                self._nearest_edit_probes(camera.position, view[0])
            if self._light_changed:
                self._light_changed = False
                self._light_change_probes(camera, view)
        st.probes["edit"] = self._edit_probes(occupied)
        st.rays += st.probes["edit"] * self.config.rays_initial
        st.ms["irradiance_update"] = (time.perf_counter() - t) * 1e3

        self.frame += 1
        self.stats = st
        return st

    def _move(self, pos, st: FrameStats):
        from .probes.init import init_new_probes, reset_after_sky_change
        from .voxels.fill import edit_boxes, fill_slabs, revoxelize_changes

        changes = self.scene.changes_since(self._revision)
        # a material change (wetness, season: clipgi.scene.surface) changes albedo everywhere: the same re-fill of
        # every voxel over frames and probe reset as a light change
        lighting_changed = any(c.kind in ("lighting", "material") for c in changes)
        if any(c.kind == "geometry" for c in changes):  # an emitter added, moved or removed lights everywhere
            before = self._area
            after = self.area_lights
            lighting_changed |= before is None or not (
                np.array_equal(before.vertices, after.vertices) and np.array_equal(before.radiance, after.radiance))
        if lighting_changed:
            self._sky_map, self._sky_cube = sky_arrays(self.scene.sky)
            if self.config.light_change_rescale:
                self._rescale_probes()
        v_slabs = self.voxels.clipmap.recenter(pos)
        p_slabs = self.probes.clipmap.recenter(pos)
        args = self._lighting()
        if v_slabs:
            fill_slabs(self.voxels, self.scene, v_slabs, args)
        if any(c.kind == "geometry" for c in changes):
            # every cascade's voxels in each edited box and its sun shadow (config.edit_shadow_reach) are rebuilt
            reach = float(self.config.edit_shadow_reach)
            slabs = revoxelize_changes(self.voxels, self.scene, self._revision, args, shadow_reach=reach)
            st.edits = sum(c.kind == "geometry" for c in changes)
            st.voxels_edited = sum(x.cell_count for x in slabs)
            sun_dir = args.sun_dir if np.any(np.asarray(args.sun_irradiance) > 0.0) else np.zeros(3)
            for c, shadow in zip([c for c in changes if c.kind == "geometry" and c.bounds is not None],
                                 edit_boxes(self.scene, changes, sun_dir, reach)):
                st.probes_unsettled += self._unsettle_probes(c.bounds)
                st.probes_unsettled += self._unsettle_probes(shadow, reach=0.0)  # what now sees (no) sun
            self._edit_order_pending = True  # ordered by what this frame sees (GI.update)
        if lighting_changed:
            # Re-voxelize with the triangles' own normals rather than relighting from alpha-estimated normals,
            # which cannot tell a thin wall's sunlit side from its dark one -- spread over frames (a sun that
            # moves every frame must not cost a whole re-fill every frame). A change while a pass is under way
            # does not restart it: the chunks still to do go first, then the ones this pass already did. Restarted
            # on each change, a sun moving every frame kept re-filling the finest cascade's first chunks and never
            # reached the coarser cascades, which held daylight into the night (the day-cycle video's night was
            # as bright as its afternoon).
            every = self._all_voxel_chunks()
            if self._refill:
                left = {(c.cascade, c.lo, c.hi) for c in self._refill}
                every = self._refill + [c for c in every if (c.cascade, c.lo, c.hi) not in left]
            self._refill = every
            reset_after_sky_change(self.probes)
            self._light_changed = True  # GI.update re-traces the probes in view once it has the frame's depth
            st.relit = True
        if any(c.kind == "material" for c in changes):
            self._material_retrace = True
        if self._refill:
            n = len(self._refill) if self.config.refill_chunks_per_frame <= 0 else self.config.refill_chunks_per_frame
            todo = [c for c in (self._clip_to_cascade(x) for x in self._refill[:n]) if c is not None]
            del self._refill[:n]
            if todo:
                fill_slabs(self.voxels, self.scene, todo, args)
                st.voxels_refilled = sum(x.cell_count for x in todo)
        if self._material_retrace and not self._refill:
            # surfaces changed colour everywhere (clipgi.scene.surface) and every voxel has been re-voxelized with
            # it: the probes within config.edit_reach of the camera lose their history (their next trace replaces
            # their values) and are re-traced config.edit_retrace_passes times, nearest first, as around an edit.
            # Left to the queues, as after a light change, open ground's E_down under snow made 9 % of its step in
            # 30 frames; unsettled at the change itself, their one replacing trace saw half-refilled voxels and the
            # blended passes after it reached 89 %.
            self._material_retrace = False
            st.probes_unsettled += self._unsettle_probes((pos, pos), reach=float(self.config.edit_reach))
            self._edit_order_pending = True  # ordered by what this frame sees (GI.update)
        if not self._refill and self.config.background_voxel_slabs > 0:
            # background refresh of cascade 0 (config.py says why), one slab after another
            cuts = self._chunk_cuts(0, int(self.config.background_voxel_slabs))
            slab = self._voxel_chunk(0, cuts, self._bg_chunk % (len(cuts) - 1))
            self._bg_chunk = (self._bg_chunk + 1) % (len(cuts) - 1)
            fill_slabs(self.voxels, self.scene, [slab], args)
            st.voxels_refreshed = slab.cell_count
        self._revision = self.scene.revision
        if p_slabs:
            s = init_new_probes(self.probes, p_slabs, self.voxels, self._sky_map, self._sky_cube, self.config,
                                triangles=self._probe_triangles())
            st.probes_initialized = s["copied"]
            st.rays += s["rays"]
        st.voxel_slabs = len(v_slabs)
        st.voxels_filled = sum(s.cell_count for s in v_slabs)

    def _background_probes(self, occupied) -> int:
        """Trace config.background_probes_per_frame probes of the finest cascade that hold geometry (in view
        or not), round-robin through a list of them rebuilt once per pass, with rays_initial rays
        (``occupied``: the voxels' occupied_bounds)."""
        from .probes import WEIGHT_BURIED, WEIGHT_EMPTY
        from .probes.intersect import probes_intersect
        from .probes.update import trace_probes

        k = int(self.config.background_probes_per_frame)
        if k <= 0:
            return 0
        w0 = self.probes.weight[0]

        def storage_ids(flat):
            return np.concatenate([np.zeros((len(flat), 1), np.int64),
                                   np.stack(np.unravel_index(flat, w0.shape), axis=1)], axis=1).astype(np.int64)

        if self._bg_probe >= self._bg_len:  # a new pass: which cascade-0 probes hold geometry now
            flat = np.flatnonzero((w0 != WEIGHT_EMPTY) & (w0 != WEIGHT_BURIED))
            keep = probes_intersect(self.probes, self.voxels, storage_ids(flat)) if len(flat) else flat > 0
            flat = flat[keep]
            if len(flat) > BACKGROUND_LIST_MAX:  # bounded memory: every n-th, a different share each pass
                n = -(-len(flat) // BACKGROUND_LIST_MAX)
                self._bg_pass = (self._bg_pass + 1) % n
                flat = flat[self._bg_pass::n]
            self._bg_list[:len(flat)] = flat  # 4 B a probe, counted in the temporal buffers
            self._bg_len = len(flat)
            self._bg_probe = 0
        ids = storage_ids(self._bg_list[self._bg_probe:min(self._bg_probe + k, self._bg_len)].astype(np.int64))
        self._bg_probe += k
        if len(ids):
            trace_probes(self.probes, self.voxels, ids, self.config.rays_initial, self._sky_map, self.config,
                         occupied=occupied, sky_cube=self._sky_cube, triangles=self._probe_triangles())
        return len(ids)

    def _nearest_edit_probes(self, pos, queue=None) -> None:
        """Keep the config.edit_retrace_max probes of the edit re-trace list nearest to the camera at ``pos``,
        nearest first: what the viewer sees settles first, and a pass stays a few frames long. ``queue``: the
        frame's candidate map (probes.selection.candidate_map: >= 0 where a probe is in view and not hidden
        behind what the camera sees); the probes in view then come first, nearest first, and the rest after.
        By distance alone, an opened room's list of 2,048 filled up with probes outside its walls and under its
        floor near the camera while the far half of the room, in view, waited in the free queue (its probes
        still read the closed room's 0 after 60 frames: the room settled at 92 % of a fresh GI's light)."""
        ids = self._edit_ids
        if not len(ids):
            return
        key = self._probe_distances(ids, pos)
        open_sky = ~self._under_cover(ids) if not self._light_list_running else np.zeros(len(ids), bool)
        if queue is not None:
            hidden = queue[ids[:, 0], ids[:, 1], ids[:, 2], ids[:, 3]] < 0
            order = np.lexsort((key, hidden, open_sky))
        else:
            order = np.lexsort((key, open_sky))
        self._edit_ids = ids[order[:max(int(self.config.edit_retrace_max), 0)]]
        self._edit_cursor = 0
        self._edit_open_left = not self._light_list_running  # the open ones leave after the first pass

    def _probe_centres(self, ids) -> np.ndarray:
        """(N, 3) world centres of the probes with storage ids ``ids`` ((N, 4): cascade, x, y, z)."""
        cm = self.probes.clipmap
        o = cm.origins[ids[:, 0]]
        cell = o + np.mod(ids[:, 1:] - o, cm.resolution)  # storage -> world cell
        return (cell + 0.5) * cm.cell_sizes[ids[:, 0]][:, None]

    def _probe_distances(self, ids, pos) -> np.ndarray:
        """Distances (m) from ``pos`` to the centres of the probes with storage ids ``ids`` ((N, 4): cascade, x, y, z)."""
        return np.linalg.norm(self._probe_centres(ids) - np.asarray(pos, float), axis=1)

    def _light_level(self) -> np.ndarray:
        """(3,) W/m^2: the scene's sun on a level plane plus its sky's upward irradiance (config.light_change_rescale)."""
        e = np.asarray(self._sky_cube[2], np.float64).copy()  # the +y face (trace.sky.FACE_AXES)
        sun = self.scene.sun
        if sun is not None and sun.direction[1] > 0.0:
            e += np.asarray(sun.irradiance, np.float64) * sun.direction[1]
        return e

    def _rescale_probes(self) -> None:
        """config.light_change_rescale: scale every computed probe by the light level's ratio new / old per
        channel (LIGHT_LEVEL_FLOOR keeps a dark scene's ratio finite), within [1 / RESCALE_MAX, RESCALE_MAX]."""
        from .packing import decode_rgb9e5_array, encode_rgb9e5_array
        from .probes import WEIGHT_BURIED, WEIGHT_EMPTY

        new, old = self._light_level(), self._level
        self._level = new
        if old is None:
            return
        ratio = np.clip((new + LIGHT_LEVEL_FLOOR) / (old + LIGHT_LEVEL_FLOOR), 1.0 / RESCALE_MAX, RESCALE_MAX)
        if np.allclose(ratio, 1.0, rtol=1e-6):
            return
        w = self.probes.weight
        live = (w != WEIGHT_EMPTY) & (w != WEIGHT_BURIED)
        faces = self.probes.faces[live]  # (n, 6) packed
        self.probes.faces[live] = encode_rgb9e5_array(decode_rgb9e5_array(faces) * ratio)
        self.probes.changes.mark_all()

    def _light_change_probes(self, camera, view) -> None:
        """After a light change: the probes in view (the queues' candidates for this frame's frustum and depth,
        buried ones left out), the config.light_change_retrace_max nearest the camera, join the edit re-trace
        list (GI._edit_probes), which then runs config.light_change_retrace_passes times over it. They become
        WEIGHT_COPIED, as an edit's nearest probes do: their values stay for shading, and their next trace takes
        the new light at once instead of blending a third of it in. A light change while such a list is still
        being traced (a sun moving every frame) only renews its passes: the list and its cursor stay, and its
        probes blend as the sky change's weight says, so a moving sun is followed without every trace
        replacing the last. ``view``: the frame's probes.selection.candidate_map."""
        from .probes import WEIGHT_BURIED, WEIGHT_COPIED

        passes, most = int(self.config.light_change_retrace_passes), int(self.config.light_change_retrace_max)
        if passes <= 0 or most <= 0:
            return
        if self._light_list_running:
            self._edit_passes = max(self._edit_passes, passes)
            return
        queue, _, dist = view
        flat = np.flatnonzero((queue >= 0) & (self.probes.weight != WEIGHT_BURIED))
        flat = flat[np.argsort(dist.reshape(-1)[flat], kind="stable")[:most]]
        ids = np.stack(np.unravel_index(flat, queue.shape), axis=1).astype(np.int64)
        self.probes.weight[tuple(ids.T)] = WEIGHT_COPIED
        self.probes.changes.mark_all()
        if len(self._edit_ids):  # an edit's list still running: one list, nearest first
            ids = np.unique(np.concatenate([self._edit_ids, ids]), axis=0)
            order = np.argsort(self._probe_distances(ids, camera.position), kind="stable")
            ids = ids[order]
        self._edit_ids = ids[:EDIT_LIST_MAX]
        self._edit_cursor = 0
        self._edit_passes = max(self._edit_passes, passes)
        self._light_list_running = True

    def _edit_probes(self, occupied) -> int:
        """Re-trace the probes the last edits sent to the fast queue (GI._unsettle_probes), config.edit_retrace_per_frame
        a frame with rays_initial rays, config.edit_retrace_passes times over the list (``occupied``: the voxels'
        occupied_bounds). Returns how many were traced."""
        from .probes.update import trace_probes

        k = int(self.config.edit_retrace_per_frame)
        if self._edit_passes <= 0 or k <= 0 or not len(self._edit_ids):
            return 0
        ids = self._edit_ids[self._edit_cursor:self._edit_cursor + k]
        self._edit_cursor += k
        if self._edit_cursor >= len(self._edit_ids):
            self._edit_cursor = 0
            self._edit_passes -= 1
            if self._edit_open_left and not self._light_list_running:  # one trace gives an open probe its light
                self._edit_ids = self._edit_ids[self._under_cover(self._edit_ids)]
            self._edit_open_left = False
        if self._edit_passes <= 0:  # done: the list goes (its storage ids would go stale as the clipmap scrolls)
            self._edit_ids = self._edit_ids[:0]
            self._light_list_running = False
        if self.config.edit_retrace_replace and not self._light_list_running:  # a geometry edit's list: each
            # pass replaces the values, as the teleport's passes do (a light change's blends: a sun moving every
            # frame would keep the probes in view at a fresh rays_initial estimate)
            from .probes import WEIGHT_BURIED, WEIGHT_COPIED, WEIGHT_EMPTY

            for c in np.unique(ids[:, 0]):
                sel = ids[ids[:, 0] == c]
                w = self.probes.weight[c][sel[:, 1], sel[:, 2], sel[:, 3]]
                w = np.where((w == WEIGHT_EMPTY) | (w == WEIGHT_BURIED), w, WEIGHT_COPIED)
                self.probes.weight[c][sel[:, 1], sel[:, 2], sel[:, 3]] = w
        trace_probes(self.probes, self.voxels, ids, self.config.rays_initial, self._sky_map, self.config,
                     occupied=occupied, sky_cube=self._sky_cube, triangles=self._probe_triangles())
        return len(ids)

    def _unsettle_probes(self, box, reach: float | None = None) -> int:
        """After a geometry edit: probes within ``reach`` (0: one probe cell in each cascade; given for an edit's
        sun shadow, where buried probes stay buried) metres of the edited box may see different light now, so their history no longer describes what they see. None:
        config.edit_reach, where the probes beyond config.edit_fast_reach only drop to WEIGHT_VALID (values
        kept, the least converged blended weight: favoured in their queue and blended fastest) and those
        within it are treated as follows, so that the fast queue is not flooded. Computed ones become WEIGHT_COPIED
        ("not really computed"): their values are kept for shading, the intersecting ones go to the initial
        queue (relit as soon as seen, with rays_initial rays) and the next trace of any of them replaces its
        values instead of blending into them. Buried ones inside the box itself become empty (the solid that
        buried them may be gone).

        Why not WEIGHT_SKY_CHANGED, as a sky change does: kept values are then blended 0.29 a trace and the
        unsettled probes wait in the intersecting queue among ~10^5 others. In test_gi's room-opening test the
        floor read 0.27-0.45 of the open sky 6 frames after the wall and ceiling went (seeds 0-3, converged
        ~0.77); this way it reads 0.27-0.68 after one frame and 0.69-0.70 after two.

        This is the seed's fast queue for probes that need an update, in every cascade. Returns how many probes
        were unsettled (made WEIGHT_COPIED or WEIGHT_VALID; buried ones emptied are not counted)."""
        from .probes import WEIGHT_BURIED, WEIGHT_COPIED, WEIGHT_EMPTY, WEIGHT_VALID

        cm = self.probes.clipmap
        lo, hi = np.asarray(box[0], float), np.asarray(box[1], float)
        count = 0
        for c in range(cm.cascades):
            h = cm.cell_sizes[c]
            if reach is None:  # the wide ring first, then the fast one inside it, then the buried in the box
                tiers = ((float(self.config.edit_reach), WEIGHT_VALID),
                         (max(float(self.config.edit_fast_reach), h), WEIGHT_COPIED), (h, WEIGHT_EMPTY))
            else:  # an edit's sun shadow (GI._move): only the light changed there, what buried a probe did not
                tiers = ((float(reach) if reach > 0 else h, WEIGHT_COPIED),)
            for reach_c, state in tiers:
                a = np.maximum(np.floor((lo - reach_c) / h).astype(np.int64), cm.origins[c])
                b = np.minimum(np.floor((hi + reach_c) / h).astype(np.int64) + 1, cm.origins[c] + cm.resolution)
                if np.any(b <= a):
                    continue
                idx = np.ix_(*[np.mod(np.arange(a[k], b[k]), cm.resolution[k]) for k in range(3)])
                w = self.probes.weight[c][idx]
                if state == WEIGHT_EMPTY:
                    pick = w == WEIGHT_BURIED
                else:
                    pick = (w > state) & (w != WEIGHT_BURIED)
                    count += int(pick.sum())
                w[pick] = state
                if state in (WEIGHT_COPIED, WEIGHT_VALID) and pick.any() and self.config.edit_retrace_passes > 0:
                    loc = np.nonzero(pick)
                    sid = np.stack([np.full(len(loc[0]), c)] + [idx[k].reshape(-1)[loc[k]] for k in range(3)], axis=1)
                    if state == WEIGHT_VALID:  # of the wide ring, those under cover
                        sid = sid[self._under_cover(sid)]
                    self._edit_ids = np.unique(np.concatenate([self._edit_ids, sid.astype(np.int64)]),
                                               axis=0)[:EDIT_LIST_MAX]
                    self._edit_cursor = 0
                    self._edit_passes = int(self.config.edit_retrace_passes)
                self.probes.weight[c][idx] = w
                self.probes.changes.mark_box(c, a, b)
        return count

    def _under_cover(self, ids) -> np.ndarray:
        """(N,) bool for the probes with storage ids ``ids`` ((N, 4)): under cover, where the voxel columns straight
        up and straight down from the probe's centre, config.edit_reach long, each let through less than
        SHELTER_TRANSMITTANCE (a roof above and a floor below), and the centre's own voxel does not (a probe in
        a wall or slab, nudged out, is not in a room's air). An edit changes such a probe's light through
        bounces, which build up one a trace, where a probe open to the sky takes most of its new light at its
        next trace: the edit re-trace list takes them beyond config.edit_fast_reach too, first, every pass
        (an opened sunlit room 6 m deep, whose far half held the closed room's 0 out of view: 81 % of its new
        light after 30 frames). Down too: the air under a 0.5 m ground slab filled the list otherwise (4,715
        probes there against the room's 1,249)."""
        from .trace.voxel_march import trace_transmittance

        reach = float(self.config.edit_reach)
        if not len(ids) or not reach > 0:
            return np.zeros(len(ids), bool)
        centre = self._probe_centres(ids)
        up = np.tile([0.0, 1.0, 0.0], (len(centre), 1))
        covered = trace_transmittance(self.voxels, centre, up, t_max=SHELTER_START) >= SHELTER_TRANSMITTANCE
        for d in (up, -up):
            covered[covered] = trace_transmittance(self.voxels, centre[covered], d[covered],
                                                   t_max=reach) < SHELTER_TRANSMITTANCE
        return covered

    def _all_voxel_chunks(self) -> list:
        """Every voxel cascade cut into config.refill_chunks_per_cascade slabs along x, finest first."""
        k = int(self.config.refill_chunks_per_cascade)
        return [s for c in range(self.voxels.clipmap.cascades) for s in self._voxel_chunks(c, k)]

    def _voxel_chunks(self, cascade: int, k: int) -> list:
        """Voxel cascade ``cascade``'s current box cut into k slabs along x (fewer when k > its width)."""
        cuts = self._chunk_cuts(cascade, k)
        return [self._voxel_chunk(cascade, cuts, i) for i in range(len(cuts) - 1)]

    def _chunk_cuts(self, cascade: int, k: int) -> np.ndarray:
        """The x cuts of _voxel_chunks: distinct world cells, box start to box end."""
        cm = self.voxels.clipmap
        lo = cm.origins[cascade][0]
        return np.unique(np.linspace(lo, lo + cm.resolution[0], max(k, 1) + 1).round().astype(np.int64))

    def _voxel_chunk(self, cascade: int, cuts, i: int):
        """Slab i of _voxel_chunks (the background refresh takes one a frame: building all 64 took 0.3 ms)."""
        from .clipmap import Slab

        cm = self.voxels.clipmap
        lo, hi = cm.origins[cascade], cm.origins[cascade] + cm.resolution
        return Slab(cascade, (int(cuts[i]), int(lo[1]), int(lo[2])), (int(cuts[i + 1]), int(hi[1]), int(hi[2])))

    def _clip_to_cascade(self, slab):
        """A queued slab cut to its cascade's current box (it may have scrolled since); None if nothing is left."""
        from .clipmap import Slab

        cm = self.voxels.clipmap
        lo = np.maximum(slab.lo, cm.origins[slab.cascade])
        hi = np.minimum(slab.hi, cm.origins[slab.cascade] + cm.resolution)
        if np.any(hi <= lo):
            return None
        return Slab(slab.cascade, tuple(int(v) for v in lo), tuple(int(v) for v in hi))

    def _teleport(self, pos, st: FrameStats):
        """Seed "Initial lighting -- chicken-and-egg problem": (1) voxelize, light with direct light only;
        (2) irradiance from sky and that second bounce: the probes whose trilinear support holds geometry
        traced with config.rays_teleport_first rays (this pass only lights the voxels of (3), each voxel
        averaging several probes, and a voxel face is only ever interpolated from such probes); (3) light the
        same voxels again, with their triangle normals, from that irradiance (what re-voxelizing would give);
        (4) every probe traced once more through the lit voxels, so the first frame starts from two bounces
        everywhere, enclosed rooms included (copying from a coarser cascade there would let the coarse probes'
        outdoor light in): the probes whose trilinear support holds geometry -- all that surfaces are shaded
        with -- with config.rays_new_probe rays (the notes' first raycast), free-space probes (every cascade)
        with config.rays_teleport_first (the free queue refines them). With config.bounce_at_hit,
        config.teleport_bounce_passes passes over every probe with config.rays_teleport_first rays come before (4),
        each adding one more bounce everywhere; (5) config.teleport_gather_passes more bounces for the probes near
        geometry over (4)'s recorded rays, without tracing them again (clipgi.probes.gather)."""
        from .probes.gather import BounceRecord, gather_bounces
        from .probes.intersect import occupancy_bricks, probes_intersect
        from .voxels.fill import fill_slabs, light_slabs

        self._sky_map, self._sky_cube = sky_arrays(self.scene.sky)
        self._level = self._light_level()  # what the teleport's probes will hold (GI._rescale_probes)
        self._revision = self.scene.revision
        v_slabs = self.voxels.clipmap.recenter(pos, force=True)
        self.probes.clipmap.recenter(pos, force=True)
        self._refill = []  # everything is re-voxelized below
        self._edit_ids, self._edit_passes = self._edit_ids[:0], 0  # and every probe traced
        self._light_changed = self._light_list_running = self._edit_order_pending = False
        self.probes.changes.mark_all()
        direct_only = self._lighting(indirect=False)
        surfaces = fill_slabs(self.voxels, self.scene, v_slabs, direct_only, keep_surfaces=True)  # (1)
        first = int(self.config.rays_teleport_first)
        bricks = occupancy_bricks(self.voxels.alpha)  # the occupancy stays as (1) left it until the end

        def rays_of(ids, full_rays, free_rays):
            return np.where(probes_intersect(self.probes, self.voxels, ids, bricks), full_rays, free_rays)

        st.rays += self._trace_all_probes(lambda ids: rays_of(ids, first, 0))  # (2)
        if not self.config.bounce_at_hit:  # (3) the same voxels, albedo, normals (with bounce_at_hit the voxels
            light_slabs(self.voxels, v_slabs, self._lighting(), surfaces)  # keep direct light: (4) adds the bounce)
        del surfaces
        extra = int(self.config.teleport_bounce_passes) if self.config.bounce_at_hit else 0
        for _ in range(extra):  # more bounces first, one a pass: the probes near geometry, the first pass's rays
            st.rays += self._trace_all_probes(lambda ids: rays_of(ids, first, 0), keep=True)
        gather = int(self.config.teleport_gather_passes) if self.config.bounce_at_hit else 0
        record = BounceRecord(int(self.config.rays_new_probe)) if gather and self.config.trace != "triangles" else None
        st.rays += self._trace_all_probes(lambda ids: rays_of(ids, int(self.config.rays_new_probe), first),
                                          keep=True, record=record)  # (4)
        if record is not None:  # (5) more bounces over (4)'s rays, without tracing them again
            gather_bounces(self.probes, self.voxels, record, gather, self._sky_cube, self.config)
            del record
        st.teleported = True
        st.voxel_slabs = len(v_slabs)
        st.voxels_filled = sum(x.cell_count for x in v_slabs)
        st.probes_initialized = int(self.probes.weight.size)

    def _trace_all_probes(self, rays_of, keep: bool = False, record=None) -> int:
        """Trace every probe, taking the result at once (first raycast), coarse cascades first; ``rays_of(ids)``
        gives the rays of each probe of a chunk (0: left empty). ``keep``: the probes' values of the pass before
        stay readable until each is traced again (WEIGHT_COPIED: the bounce at the hit reads them,
        config.bounce_at_hit), else every probe starts empty. ``record``: a clipgi.probes.gather.BounceRecord that
        keeps the rays of the probes traced with its ray count. Returns the rays traced."""
        from .probes import WEIGHT_BURIED, WEIGHT_COPIED, WEIGHT_EMPTY, WEIGHT_FIRST_RAYCAST
        from .probes.update import trace_probes
        from .trace.voxel_march import occupied_bounds

        w = self.probes.weight
        if keep:
            w[(w != WEIGHT_EMPTY) & (w != WEIGHT_BURIED)] = WEIGHT_COPIED
        else:
            w[:] = WEIGHT_EMPTY
        total = 0
        _, alpha, v_origins, _, v_res = self.voxels.kernel_args()
        occupied = occupied_bounds(alpha, v_origins, v_res)
        shape = w.shape
        for c in reversed(range(shape[0])):
            ids = np.stack(np.unravel_index(np.arange(int(np.prod(shape[1:]))), shape[1:]), axis=1)
            ids = np.concatenate([np.full((len(ids), 1), c), ids], axis=1).astype(np.int64)
            for chunk in range(0, len(ids), TELEPORT_CHUNK):
                part = ids[chunk:chunk + TELEPORT_CHUNK]
                rays = rays_of(part)
                for n in np.unique(rays[rays > 0]):
                    keep_rays = record is not None and int(n) == record.ray_count
                    out = trace_probes(self.probes, self.voxels, part[rays == n], int(n), self._sky_map,
                                       self.config, fixed_weight=WEIGHT_FIRST_RAYCAST, occupied=occupied,
                                       sky_cube=self._sky_cube, triangles=self._probe_triangles(), record=keep_rays)
                    if keep_rays:
                        record.add(part[rays == n], out)
                    total += out["rays"]
        return total

    def _feedback(self, gb) -> int:
        from .relight import relight_samples
        from .voxels.feedback import feedback

        idx = np.flatnonzero(gb.mask.reshape(-1))
        if len(idx) == 0:
            return 0, np.zeros((0, 3), np.float32)
        pick = getattr(gb, "prepicked", None)  # a g-buffer gathered in advance (async, frame_pipeline "gpu")
        if pick is None:
            n = min(int(self.config.feedback_pixels), len(idx))
            # in scanline order: neighbouring samples then read neighbouring probes and voxels (the draws stay random)
            pick = np.sort(idx[self.rng.integers(0, len(idx), n)])
        n = len(pick)
        if n == 0:
            return 0, np.zeros((0, 3), np.float32)

        def rows(a):  # np.take: a sixth of the time of a[pick] on (H * W, 3) rows (0.013 vs 0.075 ms)
            return np.take(a.reshape(-1, a.shape[-1]), pick, axis=0)

        if hasattr(gb, "gather"):  # a g-buffer left on the GPU (clipgi.render.gbuffer_gather): these rows only
            g = gb.gather(pick)
            direct, pos, nrm, alb, emission = g["direct"], g["position"], g["normal"], g["albedo"], g["emission"]
        else:
            direct = None if gb.direct_irradiance is None else rows(gb.direct_irradiance)
            pos, nrm, alb, emission = rows(gb.position), rows(gb.normal), rows(gb.albedo), rows(gb.emission)
            if np.any(np.einsum("ij,ij->i", nrm, nrm) < 1e-24):  # a unit normal is needed to relight the pixel
                raise ValueError("gbuffer normal is the zero vector at a surface pixel (object_id >= 0): give unit "
                                 "normals there, or object_id -1 for background")
            if getattr(gb, "origin", None) is not None:  # positions relative to it (far from the world origin)
                pos = pos.astype(np.float64) + gb.origin
        if self.area_lights.count:  # area lights' emission is direct light (added where it lands), not voxel
            emission = np.zeros((n, 3), np.float32)  # radiance: leave it out
        args = self._lighting()
        exact = self.area_lights.count and self.config.area_light_shadows == "triangles"
        if exact:  # the kernel lights everything else; the area lights come with exact shadows, added here
            args = replace(args, area_v=np.zeros((0, 3, 3)), area_n=np.zeros((0, 3)), area_l=np.zeros((0, 3)))
        radiance = relight_samples(self.voxels, args, pos, nrm, alb, emission, direct,
                                   visibility=self.config.feedback_visibility)
        if exact:
            unit = nrm / np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-30)
            radiance = radiance + (np.clip(alb, 0.0, None) / np.pi * self._area_direct(pos, unit)).astype(np.float32)
        windows = (*self.scene.window_planes(), self.scene.window_boxes()) if self.scene.window_volumes else None
        feedback(self.voxels, pos, nrm, radiance, self.rng, albedo=alb, windows=windows, indoor=self._indoor())
        return n, np.array(pos, np.float32)

    def _side_rays(self, origins, directions, t_max):
        """Triangle ray test for the sampler's stuck visibility starts (config.sampler_side_rays); the occluder is
        built only when some point needs it."""
        return self._triangle_occluder().occluded(origins, directions, t_max)

    def _indoor(self):
        """The scene's indoor volumes as kernel arrays (planes, spans, boxes), None without any."""
        if not self.scene.indoor_volumes:
            return None
        return (*self.scene.indoor_planes(), self.scene.indoor_boxes())

    # -- queries --------------------------------------------------------------------------------------
    def irradiance(self, points, normals) -> np.ndarray:
        """Diffuse irradiance (N, 3) float32 in W/m^2 from the sky, area lights (emissive meshes, direct and
        bounced) and bounced light at world ``points`` on surfaces with ``normals`` -- excluding the direct
        sun and punctual lights, which the renderer adds. A point outside every cascade gets the open sky's
        contribution."""
        e = irradiance_at(self.probes, points, normals, self._sky_cube, self.voxels, indoor=self._indoor(),
                          occluded=self._side_rays if self.config.sampler_side_rays else None)
        if self.area_lights.count:
            n = np.asarray(normals, np.float64)
            n = n / np.linalg.norm(n, axis=1, keepdims=True)  # irradiance_at has validated them
            e = (e + self._area_direct(np.asarray(points, np.float64), n)).astype(np.float32)
        return e

    def render(self, camera: Camera, pipeline: str | None = None, half_res: bool | None = None) -> np.ndarray:
        """Linear radiance (H, W, 3): the renderer's direct light + albedo / pi x ``irradiance``, seen through the
        weather's height fog when scene.weather has fog_density > 0 (clipgi.render.fog).
        pipeline: "numpy" or "gpu" (None: config.frame_pipeline, which says what each does); half_res: with
        "gpu", the irradiance at half resolution (None: config.half_res_lighting)."""
        check_type(camera, "camera", Camera, "a clipgi.Camera")
        pipeline = self.config.frame_pipeline if pipeline is None else pipeline
        if pipeline not in ("numpy", "gpu"):
            raise ValueError(f"pipeline must be 'numpy' or 'gpu', got {pipeline!r}")
        if pipeline == "gpu" and self.renderer.backend != "gl":
            pipeline = "numpy"  # no OpenGL (clipgi.render.embree_renderer): no irradiance textures to sample
        t = time.perf_counter()
        if pipeline == "gpu":
            extra = None
            if self.area_lights.count:  # the shader has no area lights: their direct light comes from the CPU
                def extra(p, n):
                    n = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
                    return self._area_direct(np.asarray(p, np.float64), n)
            half = self.config.half_res_lighting if half_res is None else bool(half_res)
            image = self.renderer.render_frame(self.scene, camera, gi=self.gpu_textures(), extra=extra,
                                               half_res=half)
            weather = self.scene.weather
            if weather is not None and weather.fog_density > 0.0:
                depth = self.renderer.current_gbuffer_gpu(camera).depth
                image = self._fog(image, camera, depth)
        else:
            image, gb = self.renderer.render(self.scene, camera, indirect=self.irradiance, return_gbuffer=True)
            image = self._fog(image, camera, gb.depth)
        self.stats.ms["lighting"] = (time.perf_counter() - t) * 1e3
        return image

    def _fog(self, image, camera: Camera, depth) -> np.ndarray:
        """The weather's height fog over a composed image (clipgi.render.fog), lit by the sun and by the probes'
        irradiance in the air; ``depth``: (H, W) view-axis depth, inf for the sky. The image itself without fog."""
        weather = self.scene.weather
        if weather is None or weather.fog_density <= 0.0:
            return image
        from .render.fog import apply_fog

        dirs = camera.pixel_directions().astype(np.float64)
        cos = np.maximum(dirs @ camera.forward, 1e-6)
        distance = np.asarray(depth, np.float64) / cos  # along the ray (inf stays inf)

        return apply_fog(image, distance, dirs, camera.position, weather, self.scene.sun, self._air_ambient(),
                         self.config.fog_samples)

    def _air_ambient(self):
        """J_ambient(points) for the fog (clipgi.render.fog): the mean of the six faces of the irradiance volume / pi,
        plain trilinear (a point in the air has no surface to test visibility from). The probes' face mean is taken
        first -- a copy of the volume whose six faces all hold it, and the sky cube's mean -- so each point costs one
        lookup, not six (trilinear weights do not depend on the face; only the sampler's normal bias, a fraction of
        a probe cell along the one normal asked, differs from six lookups)."""
        import copy

        from .packing import decode_rgb9e5_array, encode_rgb9e5_array
        from .probes.volume import FACE_COUNT

        key = (self.frame, id(self.probes), id(self.probes.faces), id(self._sky_cube))
        cached = getattr(self, "_air_cache", None)
        if cached is not None and cached[0] == key:  # the probes change only in update: one copy a frame
            air, sky = cached[1]
        else:
            mean = decode_rgb9e5_array(self.probes.faces).mean(axis=-2)  # (C, X, Y, Z, 3)
            air = copy.copy(self.probes)
            air.faces = np.ascontiguousarray(np.repeat(encode_rgb9e5_array(mean)[..., None], FACE_COUNT, axis=-1))
            sky = np.broadcast_to(np.asarray(self._sky_cube, np.float64).mean(axis=0), (FACE_COUNT, 3)).copy()
            self._air_cache = (key, (air, sky))

        def ambient(points):
            p = np.asarray(points, np.float64)
            up = np.broadcast_to(np.array([0.0, 1.0, 0.0]), p.shape)
            return irradiance_at(air, p, up, sky).astype(np.float64) / np.pi

        return ambient

    def gpu_textures(self):
        """The irradiance volume and voxel alpha as textures in the renderer's GL context
        (clipgi.render.irradiance_textures), synced with the current GI state (in place: what changed)."""
        from .render.irradiance_textures import IrradianceTextures

        if self.renderer.backend != "gl":
            raise RuntimeError("gpu_textures needs the OpenGL renderer; this GI renders on the CPU "
                               "(config.render_backend, CLIPGI_NO_GL or no OpenGL context)")
        tex = self._gpu_tex
        if tex is None or tex.ctx is not self.renderer.ctx:
            tex = self._gpu_tex = IrradianceTextures(self.renderer.ctx, self.config)
        tex.sync(self.probes, self.voxels, self._sky_cube, self._indoor())
        return tex

    def memory_bytes(self) -> int:
        """Bytes of GI state: voxel clipmaps + irradiance clipmaps + temporal buffers (selection state)."""
        return int(self.voxels.memory_bytes() + self.probes.memory_bytes() + self._selection_bytes())

    def _selection_bytes(self) -> int:
        """Temporal buffers: the selection state (incl. its intersect cache) and the background refresh's probe list."""
        return int(self._selection.nbytes() + self._bg_list.nbytes + self._edit_ids.nbytes)

    def memory_table(self) -> dict:
        """The seed's "Memory footprint" slide, in bytes; "total" is the GI state. Beside it, not in the total: the
        scene triangles held for exact shadow rays and exact hits (config.voxel_sun_shadows, area_light_shadows,
        trace "triangles": those inside the coarsest voxel cascade, float32 vertices, Embree's BVH over them not
        counted) -- scene geometry like the renderer's vertex buffers, 0 until first needed."""
        tris = 0 if self._occluder is None else int(self._occluder.triangle_count) * OCCLUDER_BYTES_PER_TRIANGLE
        return {"irradiance map": self.probes.memory_bytes(), "scene representation": self.voxels.memory_bytes(),
                "temporal buffers": self._selection_bytes(), "total": self.memory_bytes(),
                "exact-shadow triangles (not in total)": tris}

    # -- async mode ---------------------------------------------------------------------------------
    def wait(self, timeout: float | None = None) -> bool:
        """Async mode: block until the worker has finished every submitted frame and install its result
        (False on timeout). A no-op returning True otherwise."""
        return True if self._async is None else self._async.wait(timeout)

    def close(self) -> None:
        """Release the Embree occluder and GPU textures and stop and join the async worker (if any; always,
        even when a release fails; calling close again is harmless); re-raises an error the worker met that
        was not raised yet."""
        self._close(raise_worker_error=True)

    def _close(self, raise_worker_error: bool) -> None:
        try:
            if self._occluder is not None:
                self._occluder.close()
            if self._gpu_tex is not None and self._renderer is not None and self._renderer.ctx is not None:
                self._gpu_tex.release()
                self._gpu_tex = None
        finally:
            if self._async is not None:
                self._async.close(raise_error=raise_worker_error)

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        # leaving on an exception: the worker is joined but its own error (if any) does not replace that one
        self._close(raise_worker_error=exc_type is None)

    def __repr__(self) -> str:
        return f"GI({self.scene.name!r}, quality={self.quality!r}, frame={self.frame})"
