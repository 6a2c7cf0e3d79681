"""The scene: meshes, instances, heightmaps, lights, sky, window / indoor volumes and (optionally) a camera.

Pure data. Every object gets a stable integer id from one counter, and every edit is recorded in a
change log (``scene.changes_since(revision)``) with the world box it touches, so the GI solver can
re-voxelize just the dirty region and knows when the light changed.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from ..errors import InputTypeError, SceneError, UnknownObjectError
from ..validation import check_rgb, check_type, shown
from .heightmap import Heightmap
from .instance_set import DEFAULT_CHUNK_SIZE, InstanceSet
from .lights import EnvironmentSky, PointLight, SpotLight, Sun, UniformSky
from .material import Material
from .mesh import Instance, Mesh, check_transform, transform_bounds
from .sunsky import HosekWilkieSky, SunSky
from .surface import Season, surface_params
from .texture import Texture
from .volumes import ConvexVolume, convex_volume, volume_arrays
from .weather import Weather

Sky = UniformSky | EnvironmentSky | HosekWilkieSky


@dataclass(frozen=True)
class Change:
    """One edit. kind: 'geometry' (bounds is the touched world box), 'lighting' or 'material' (surface albedos
    changed: wetness, season; bounds None: everywhere)."""

    revision: int
    object_id: int | None
    kind: str
    bounds: tuple[np.ndarray, np.ndarray] | None


@dataclass(frozen=True)
class DrawItem:
    """One placed copy of a mesh: what the rasterizer and voxelizer iterate over."""

    object_id: int  # the mesh id for the mesh itself, the instance id for an instance
    mesh_id: int
    mesh: Mesh
    world_from_object: np.ndarray


class Scene:
    """A dynamic scene. Units: metres, Y up, linear RGB.

    >>> scene = Scene()
    >>> floor = scene.add_mesh([[-1, 0, -1], [1, 0, -1], [1, 0, 1], [-1, 0, 1]], [[0, 3, 2], [0, 2, 1]],
    ...                        albedo=(0.5, 0.5, 0.5))
    >>> scene.sun = Sun(direction=(0, 1, 0), irradiance=3.0)
    """

    def __init__(self, name: str = "scene"):
        self.name = name
        self.meshes: dict[int, Mesh] = {}
        self.instances: dict[int, Instance] = {}
        self.heightmaps: dict[int, Heightmap] = {}
        # batched copies of one mesh each (clipgi.scene.instance_set): not draw items -- the voxel fill and the
        # rasterizer reach them through their chunk index
        self.instance_sets: dict[int, InstanceSet] = {}
        self.point_lights: dict[int, PointLight] = {}
        self.spot_lights: dict[int, SpotLight] = {}
        # convex volumes that are not geometry (clipgi.scene.volumes): windows are never voxelized, indoor
        # volumes tell interiors from outdoors
        self.window_volumes: dict[int, ConvexVolume] = {}
        self.indoor_volumes: dict[int, ConvexVolume] = {}
        self._sun: Sun | None = None
        self._sky: Sky = UniformSky((0.0, 0.0, 0.0))
        self._surface: np.ndarray | None = None  # the weathered-surface rule (clipgi.scene.surface), None: none
        self.camera = None  # a clipgi.Camera when the file defines one
        self.source: str | None = None  # the file it was loaded from
        self._next_id = 1
        self.revision = 0
        self._log: list[Change] = []
        self._bounds_cache = None  # (revision, lo, hi): see bounds
        self._volume_cache: dict[str, tuple] = {}  # kind -> (revision, planes, spans, boxes): see window_planes

    # -- ids and change log ---------------------------------------------------------------------
    def _new_id(self) -> int:
        i = self._next_id
        self._next_id += 1
        return i

    def _record(self, object_id, kind, bounds=None):
        self.revision += 1
        self._log.append(Change(self.revision, object_id, kind, bounds))

    def changes_since(self, revision: int) -> list[Change]:
        """Edits made after ``revision`` (as read from ``scene.revision`` earlier), oldest first."""
        if revision >= self.revision:  # nothing new: the usual case, asked every frame
            return []
        return [c for c in self._log if c.revision > revision]

    # -- geometry -------------------------------------------------------------------------------
    def add_mesh(self, vertices, faces, albedo=(0.8, 0.8, 0.8), emission=(0.0, 0.0, 0.0), *,
                 normals=None, uvs=None, texture: Texture | None = None, material: Material | None = None,
                 transform=None, name: str = "mesh", **material_args) -> int:
        """Add a triangle mesh and return its id. ``material_args`` go to :class:`Material`
        (roughness, metalness, opacity, alpha_cutoff, double_sided). Pass ``material`` to share one."""
        if material is not None:
            check_type(material, f"mesh {name!r}: material", Material, "a clipgi.Material or None")
        else:
            if texture is not None:
                check_type(texture, f"mesh {name!r}: texture", Texture, "a clipgi.Texture or None")
            try:
                albedo = check_rgb(albedo, "albedo", hi=1.0)
                emission = check_rgb(emission, "emission")
                material = Material(name=name, base_color=albedo, base_color_texture=texture,
                                    emission=emission, **material_args)
            except (TypeError, ValueError) as e:
                raise SceneError(f"mesh {name!r}: {e}") from None
        mesh = Mesh(vertices, faces, material=material, normals=normals, uvs=uvs, name=name, transform=transform)
        return self.add(mesh)

    def add(self, obj) -> int:
        """Add a prebuilt Mesh, Instance, Heightmap, PointLight, SpotLight or ConvexVolume; returns its id."""
        i = self._new_id()
        if isinstance(obj, Mesh):
            self.meshes[i] = obj
            self._record(i, "geometry", self._item_bounds(obj, obj.transform))
        elif isinstance(obj, Instance):
            if obj.mesh_id not in self.meshes:
                raise UnknownObjectError(f"mesh_id {obj.mesh_id} is not a mesh of the scene (its meshes: "
                                         f"{shown(sorted(self.meshes))}); add the mesh first")
            self.instances[i] = obj
            self._record(i, "geometry", self._item_bounds(self.meshes[obj.mesh_id], obj.transform))
        elif isinstance(obj, Heightmap):
            self.heightmaps[i] = obj
            self._record(i, "geometry", obj.bounds)
        elif isinstance(obj, InstanceSet):
            self.instance_sets[i] = obj
            self._record(i, "geometry", obj.bounds)
        elif isinstance(obj, PointLight):
            self.point_lights[i] = obj
            self._record(i, "lighting")
        elif isinstance(obj, SpotLight):
            self.spot_lights[i] = obj
            self._record(i, "lighting")
        elif isinstance(obj, ConvexVolume):
            # a window volume empties voxels, an indoor one changes how they are read: both re-voxelize
            (self.window_volumes if obj.kind == "window" else self.indoor_volumes)[i] = obj
            self._record(i, "geometry", obj.bounds)
        else:
            raise InputTypeError(f"cannot add {type(obj).__name__} to a Scene: give a Mesh, Instance, InstanceSet, "
                                 "Heightmap, PointLight, SpotLight or ConvexVolume")
        return i

    def add_instance(self, mesh_id: int, transform) -> int:
        """Place another copy of mesh ``mesh_id`` with a 4x4 world_from_object transform."""
        try:
            inst = Instance(mesh_id, transform)
        except ValueError as e:
            raise SceneError(str(e)) from None
        return self.add(inst)

    def add_instance_set(self, mesh: Mesh, positions, yaw=None, scale=None, *, lod_mesh: Mesh | None = None,
                         chunk_size: float = DEFAULT_CHUNK_SIZE, name: str = "instances") -> int:
        """Place many copies of ``mesh`` at once (clipgi.scene.instance_set.InstanceSet: positions (N, 3) metres,
        yaw (N,) radians about +Y, scale (N,) > 0, a chunk index over x / z) and return the set's id. The mesh is
        the set's own, not one of ``scene.meshes``; ``remove(id)`` takes the whole set away."""
        return self.add(InstanceSet(mesh, positions, yaw, scale, chunk_size=chunk_size, lod_mesh=lod_mesh,
                                    name=name))

    def add_heightmap(self, heights, cell_size: float = 1.0, origin=(0.0, 0.0), albedo=(0.3, 0.3, 0.3),
                      color_map: Texture | None = None, name: str = "terrain") -> int:
        try:
            hm = Heightmap(heights, cell_size, origin, albedo, color_map, name)
        except ValueError as e:
            raise SceneError(f"heightmap {name!r}: {e}") from None
        return self.add(hm)

    def add_point_light(self, position, intensity=(1.0, 1.0, 1.0), radius: float = 0.0, range=None) -> int:
        return self.add(PointLight(position, intensity, radius, range))

    def add_spot_light(self, position, direction, intensity=(1.0, 1.0, 1.0), inner_angle_deg=30.0,
                       outer_angle_deg=45.0, radius: float = 0.0, range=None) -> int:
        return self.add(SpotLight(position, direction, intensity, inner_angle_deg, outer_angle_deg, radius, range))

    def add_window_volume(self, lo=None, hi=None, *, center=None, half_extents=None, rotation=None, points=None,
                          name: str = "window") -> int:
        """A window / hole volume, never filled with voxels (seed: "Interiors: over-darkening"); returns its id.
        Give an axis-aligned box ``lo``, ``hi`` (world metres), an oriented box ``center``, ``half_extents``,
        ``rotation`` (3x3, columns = the box axes), or the convex hull of ``points`` (its vertices only).
        Recorded as a geometry change over its box, so the GI re-voxelizes there; ``remove(id)`` undoes it."""
        return self._add_volume("window", lo, hi, center, half_extents, rotation, points, name)

    def add_indoor_volume(self, lo=None, hi=None, *, center=None, half_extents=None, rotation=None, points=None,
                          name: str = "indoor") -> int:
        """An indoor volume (seed: "Interiors and outdoors"), given as for add_window_volume; returns its id."""
        return self._add_volume("indoor", lo, hi, center, half_extents, rotation, points, name)

    def _add_volume(self, kind, lo, hi, center, half_extents, rotation, points, name) -> int:
        try:
            vol = convex_volume(kind, lo, hi, center=center, half_extents=half_extents, rotation=rotation,
                                points=points, name=name)
        except ValueError as e:
            raise SceneError(f"{kind} volume {name!r}: {e}") from None
        return self.add(vol)

    def window_planes(self) -> tuple[np.ndarray, np.ndarray]:
        """The window volumes as kernel arrays: planes (P, 4) float64 rows (nx, ny, nz, d), n . x <= d inside,
        and spans (V, 2) int64 [first row, count] per volume (read-only; kept until the next edit)."""
        return self._volume_arrays("window")[:2]

    def window_boxes(self) -> np.ndarray:
        """(V, 6) float64 world AABBs (lo xyz, hi xyz) of the window volumes, in window_planes' order."""
        return self._volume_arrays("window")[2]

    def indoor_planes(self) -> tuple[np.ndarray, np.ndarray]:
        """As window_planes, for the indoor volumes."""
        return self._volume_arrays("indoor")[:2]

    def indoor_boxes(self) -> np.ndarray:
        """As window_boxes, for the indoor volumes."""
        return self._volume_arrays("indoor")[2]

    def _volume_arrays(self, kind: str):
        cached = self._volume_cache.get(kind)
        if cached is None or cached[0] != self.revision:
            vols = (self.window_volumes if kind == "window" else self.indoor_volumes).values()
            arrays = volume_arrays(vols)
            for a in arrays:
                a.flags.writeable = False
            cached = (self.revision, *arrays)
            self._volume_cache[kind] = cached
        return cached[1:]

    def remove(self, object_id: int) -> None:
        """Remove the object with this id (a mesh also takes its instances with it)."""
        if object_id in self.meshes:
            mesh = self.meshes.pop(object_id)
            self._record(object_id, "geometry", self._item_bounds(mesh, mesh.transform))
            for iid in [k for k, v in self.instances.items() if v.mesh_id == object_id]:
                inst = self.instances.pop(iid)
                self._record(iid, "geometry", self._item_bounds(mesh, inst.transform))
        elif object_id in self.instances:
            inst = self.instances.pop(object_id)
            self._record(object_id, "geometry", self._item_bounds(self.meshes[inst.mesh_id], inst.transform))
        elif object_id in self.heightmaps:
            hm = self.heightmaps.pop(object_id)
            self._record(object_id, "geometry", hm.bounds)
        elif object_id in self.instance_sets:
            iset = self.instance_sets.pop(object_id)
            self._record(object_id, "geometry", iset.bounds)
        elif object_id in self.point_lights:
            del self.point_lights[object_id]
            self._record(object_id, "lighting")
        elif object_id in self.spot_lights:
            del self.spot_lights[object_id]
            self._record(object_id, "lighting")
        elif object_id in self.window_volumes or object_id in self.indoor_volumes:
            vol = (self.window_volumes if object_id in self.window_volumes else self.indoor_volumes).pop(object_id)
            self._record(object_id, "geometry", vol.bounds)
        else:
            raise UnknownObjectError(f"object_id {object_id!r}: no object with this id in the scene")

    def move(self, object_id: int, world_from_object) -> None:
        """Move a mesh or an instance: its 4x4 world_from_object transform becomes ``world_from_object``.
        Recorded as a geometry change over its old box and its new one, so the GI re-voxelizes both (every
        cascade) and re-traces the probes around them, as for remove + add."""
        if object_id in self.instances:
            obj, mesh = self.instances[object_id], self.meshes[self.instances[object_id].mesh_id]
        elif object_id in self.meshes:
            obj = mesh = self.meshes[object_id]
        else:
            raise KeyError(f"no mesh or instance with id {object_id} in the scene")
        new = check_transform(world_from_object, f"move of object {object_id}")
        old = obj.transform
        obj.transform = new
        self._record(object_id, "geometry", self._item_bounds(mesh, old))
        self._record(object_id, "geometry", self._item_bounds(mesh, new))

    def mark_moved(self, object_id: int, old_transform=None) -> None:
        """Tell the scene that an object's transform was edited in place (records both boxes)."""
        if object_id in self.instances:
            inst = self.instances[object_id]
            mesh = self.meshes[inst.mesh_id]
        elif object_id in self.meshes:
            inst = mesh = self.meshes[object_id]
        else:
            raise UnknownObjectError(f"object_id {object_id!r}: no mesh or instance with this id in the scene")
        if old_transform is not None:
            self._record(object_id, "geometry", self._item_bounds(mesh, np.asarray(old_transform, float)))
        self._record(object_id, "geometry", self._item_bounds(mesh, inst.transform))

    # -- lighting -------------------------------------------------------------------------------
    @property
    def sun(self) -> Sun | None:
        return self._sun

    @sun.setter
    def sun(self, value: Sun | None):
        if value is not None and not isinstance(value, Sun):
            raise InputTypeError(f"scene.sun must be a clipgi.Sun or None, got {type(value).__name__}")
        self._sun = value
        self._record(None, "lighting")

    @property
    def sky(self) -> Sky:
        return self._sky

    @sky.setter
    def sky(self, value: Sky | None):
        if value is None:
            value = UniformSky((0.0, 0.0, 0.0))
        if not isinstance(value, (UniformSky, EnvironmentSky, HosekWilkieSky)):
            raise InputTypeError("scene.sky must be a clipgi.UniformSky, clipgi.EnvironmentSky or clipgi.HosekWilkieSky, "
                                 f"got {type(value).__name__}")
        self._sky = value
        self._record(None, "lighting")

    def set_sunsky(self, sunsky: SunSky, moon: bool = False) -> None:
        """Set ``sun`` and ``sky`` from a ``clipgi.SunSky`` (place, time, turbidity, ground albedo). ``moon``:
        while the sun is below the horizon and the moon above it, ``sun`` is the moon (``sunsky.light``)."""
        if not isinstance(sunsky, SunSky):
            raise InputTypeError(f"set_sunsky needs a clipgi.SunSky, got {type(sunsky).__name__}")
        self.sun = sunsky.light if moon else sunsky.sun
        self.sky = sunsky.sky
        if self.weather is not None:
            self.set_weather(self.weather)

    @property
    def weather(self) -> Weather | None:
        """The weather set_weather applied (None: the sun and sky as given)."""
        return getattr(self, "_weather", None)

    def set_weather(self, weather: Weather | None) -> None:
        """Weather over the scene's clear sun and sky (clipgi.scene.weather): clouds dim the sun and move its
        light into a greyer sky. The clear pair is the one set before the first call, or set since the last
        one (scene.sun / scene.sky / set_sunsky); ``None`` brings it back."""
        if weather is not None and not isinstance(weather, Weather):
            raise TypeError(f"set_weather needs a clipgi.Weather or None, got {type(weather).__name__}")
        weathered = getattr(self, "_weathered", None)
        if weathered is None or weathered[0] is not self._sun or weathered[1] is not self._sky:
            self._clear_light = (self._sun, self._sky)  # the user set sun or sky since: that is the clear pair
        sun, sky = self._clear_light
        if weather is not None:
            sun, sky = weather.apply(sun, sky)
        self.sun, self.sky = sun, sky
        self._weather, self._weathered = weather, (self._sun, self._sky)
        self._update_surface()

    @property
    def season(self) -> Season | None:
        """The season set_season applied (None: none)."""
        return getattr(self, "_season", None)

    def set_season(self, season: Season | None) -> None:
        """Snow on flat enough surfaces and autumn colour on foliage materials (clipgi.scene.surface); ``None``
        takes it away. The materials themselves are never edited: the albedo rule is applied where albedo is
        read, so setting it back restores the original albedo exactly."""
        if season is not None and not isinstance(season, Season):
            raise TypeError(f"set_season needs a clipgi.Season or None, got {type(season).__name__}")
        self._season = season
        self._update_surface()

    @property
    def surface_params(self) -> np.ndarray | None:
        """The weathered-surface rule of the current weather's wetness and season as the kernels take it
        (clipgi.scene.surface.surface_params; read-only), None when surfaces are as their materials say."""
        return self._surface

    def _update_surface(self) -> None:
        wet = 0.0 if self.weather is None else self.weather.wetness
        new = surface_params(wet, self.season)
        old = self._surface
        if (old is None) != (new is None) or (new is not None and not np.array_equal(old, new)):
            if new is not None:
                new.flags.writeable = False
            self._surface = new
            self._record(None, "material")

    # -- queries --------------------------------------------------------------------------------
    def draw_items(self) -> Iterator[DrawItem]:
        """Every placed mesh: each mesh at its own transform, then each instance."""
        for i, m in self.meshes.items():
            yield DrawItem(i, i, m, m.transform)
        for i, inst in self.instances.items():
            yield DrawItem(i, inst.mesh_id, self.meshes[inst.mesh_id], inst.transform)

    @staticmethod
    def _item_bounds(mesh: Mesh, m: np.ndarray):
        lo, hi = mesh.object_bounds()
        return transform_bounds(lo, hi, m)

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """World AABB (lo, hi) of all geometry; zeros for an empty scene. Kept until the next recorded edit
        (``revision``; transforms edited in place are announced by ``mark_moved``): the renderer asks every
        frame, and the village's ~220 placed meshes took ~2 ms of Python to bound."""
        cached = self._bounds_cache
        if cached is not None and cached[0] == self.revision:
            return cached[1].copy(), cached[2].copy()
        boxes = [self._item_bounds(d.mesh, d.world_from_object) for d in self.draw_items() if len(d.mesh.vertices)]
        boxes += [h.bounds for h in self.heightmaps.values()]
        boxes += [s.bounds for s in self.instance_sets.values() if len(s)]
        if not boxes:
            lo, hi = np.zeros(3), np.zeros(3)
        else:
            lo, hi = np.min([b[0] for b in boxes], axis=0), np.max([b[1] for b in boxes], axis=0)
        self._bounds_cache = (self.revision, lo, hi)
        return lo.copy(), hi.copy()

    @property
    def triangle_count(self) -> int:
        """Triangles of all placed meshes (instances and instance sets counted at full detail), heightmaps
        excluded."""
        return (sum(d.mesh.triangle_count for d in self.draw_items())
                + sum(s.triangle_count for s in self.instance_sets.values()))

    @property
    def materials(self) -> list[Material]:
        seen: dict[int, Material] = {}
        for m in self.meshes.values():
            seen.setdefault(id(m.material), m.material)
        for s in self.instance_sets.values():
            seen.setdefault(id(s.mesh.material), s.mesh.material)
        return list(seen.values())

    def summary(self) -> dict:
        lo, hi = self.bounds
        return {
            "name": self.name,
            "meshes": len(self.meshes),
            "instances": len(self.instances),
            "instance_sets": len(self.instance_sets),
            "set_instances": sum(len(s) for s in self.instance_sets.values()),
            "triangles": self.triangle_count,
            "heightmaps": len(self.heightmaps),
            "materials": len(self.materials),
            "emissive_materials": sum(m.is_emissive for m in self.materials),
            "point_lights": len(self.point_lights),
            "spot_lights": len(self.spot_lights),
            "window_volumes": len(self.window_volumes),
            "indoor_volumes": len(self.indoor_volumes),
            "sun": self.sun is not None,
            "sky": type(self.sky).__name__,
            "bounds_min": lo.tolist(),
            "bounds_max": hi.tolist(),
            "camera": self.camera is not None,
        }

    def __repr__(self) -> str:
        return (f"Scene({self.name!r}, meshes={len(self.meshes)}, instances={len(self.instances)}, "
                f"triangles={self.triangle_count}, heightmaps={len(self.heightmaps)})")
