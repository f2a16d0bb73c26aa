"""The task scene of the study (paper §7.2): regions A-D, two 5 cm cubes, the platform/hoop.

:func:`load_scene` reads a scene file (JSON, ``data/scene.json`` by default) into a
:class:`Scene` in the robot base frame (x forward, y to the robot's left, z up; metres);
:func:`validate_scene` refuses (:class:`~study.errors.UserError`) overlapping regions, a
region or platform outside the workspace area, or a target the robot cannot reach.

Method: docs/simulation.md, *The scene*.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Final, Protocol

import numpy as np

from pipeline.robot.workspace import default_workspace
from study.errors import UserError
from study.jsonio import read_json

FORMAT: Final[str] = "tps-lrcn-teleop/task-scene"
VERSION: Final[int] = 1
DEFAULT_SCENE: Final[Path] = Path(str(resources.files("pipeline.simulate") / "data"
                                      / "scene.json"))
REGION_NAMES: Final[tuple[str, ...]] = ("A", "B", "C", "D")  # paper §7.2
SHAPES: Final[tuple[str, ...]] = ("square", "circle")
#: heights above a support at which the tasks release a cube (the cube's centre), metres
RELEASE_LIFT_M: Final[float] = 0.004
#: clearance of a cube's bottom over the hoop's rim when it is dropped in, metres
HOOP_DROP_CLEARANCE_M: Final[float] = 0.02


class Workspace(Protocol):
    """What the scene needs of the robot workspace (``pipeline.robot.workspace``)."""

    keyposes: np.ndarray

    def contains(self, P: np.ndarray) -> np.ndarray: ...

    def project(self, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...


@dataclass(frozen=True)
class Region:
    """A marked area of the table: an axis-aligned square (side ``size``) or a circle
    (diameter ``size``) centred at ``center`` (x, y), metres."""

    name: str
    center: tuple[float, float]
    shape: str
    size: float

    @property
    def c(self) -> np.ndarray:
        return np.asarray(self.center, dtype=np.float64)

    def contains_xy(self, xy: np.ndarray) -> np.ndarray:
        """(n,) bool: points (n, 2) inside (or on) the region."""
        d = np.atleast_2d(xy) - self.c
        if self.shape == "square":
            return np.all(np.abs(d) <= self.size / 2 + 1e-12, axis=1)
        return np.hypot(d[:, 0], d[:, 1]) <= self.size / 2 + 1e-12

    def outline(self, step: float = 0.002) -> np.ndarray:
        """Points (k, 2) along the region's boundary, at most ``step`` apart."""
        h = self.size / 2
        if self.shape == "circle":
            n = max(int(np.ceil(2 * np.pi * h / step)), 16)
            a = np.linspace(0, 2 * np.pi, n, endpoint=False)
            return self.c + h * np.column_stack([np.cos(a), np.sin(a)])
        n = max(int(np.ceil(2 * h / step)), 2)
        t = np.linspace(-h, h, n + 1)
        sides = [np.column_stack([t, np.full_like(t, s)]) for s in (-h, h)]
        sides += [np.column_stack([np.full_like(t, s), t]) for s in (-h, h)]
        return self.c + np.vstack(sides)


def regions_overlap(a: Region, b: Region) -> bool:
    """Whether two regions share more than a boundary."""
    d = np.abs(a.c - b.c)
    ha, hb = a.size / 2, b.size / 2
    if a.shape == b.shape == "square":
        return bool(np.all(d < ha + hb - 1e-12))
    if a.shape == b.shape == "circle":
        return bool(np.hypot(*d) < ha + hb - 1e-12)
    sq, ci = (a, b) if a.shape == "square" else (b, a)
    nearest = np.clip(ci.c, sq.c - sq.size / 2, sq.c + sq.size / 2)
    return bool(np.hypot(*(ci.c - nearest)) < ci.size / 2 - 1e-12)


@dataclass(frozen=True)
class Platform:
    """The cylindrical platform of §7.2: a truncated cone, metres.

    Upright ("platform") it stands on its open ``bottom_diameter`` end and its closed
    ``top_diameter`` end is a surface a cube can stand on; upside down ("hoop") it stands on
    the small end with the large opening up, a container a cube can be dropped into.
    """

    region: str = "D"
    bottom_diameter: float = 0.10  # the red-marked open bottom (paper §7.2)
    top_diameter: float = 0.075  # the closed top (paper §7.2)
    height: float = 0.12  # (paper §7.2)
    wall: float = 0.004  # wall thickness of the hollow cone (not in the paper)

    def radius_at(self, z_rel: np.ndarray | float, mode: str) -> np.ndarray:
        """Outer radius (m) at height ``z_rel`` above the table, clipped to the cone."""
        s = np.clip(np.asarray(z_rel, dtype=np.float64) / self.height, 0.0, 1.0)
        lo, hi = self.bottom_diameter / 2, self.top_diameter / 2
        if mode == "hoop":
            lo, hi = hi, lo
        return lo + (hi - lo) * s

    @property
    def footprint_radius(self) -> float:
        """Radius of the circle the platform covers seen from above (either way up)."""
        return max(self.bottom_diameter, self.top_diameter) / 2


@dataclass(frozen=True)
class Scene:
    """The task scene, robot base frame, metres. See the module docstring."""

    regions: dict[str, Region]
    workspace_xy: np.ndarray  # (k, 2) polygon of the table's workspace area, in order
    table_z: float = -0.025
    cube_size: float = 0.05  # paper §7.2
    platform: Platform = field(default_factory=Platform)
    home: tuple[float, float, float] = (0.23, -0.01, 0.2)  # gripper when control starts
    source: str = ""  # file the scene came from

    # ------------------------------------------------------------------ heights
    @property
    def cube_z(self) -> float:
        """Centre height of a cube lying on the table."""
        return self.table_z + self.cube_size / 2

    @property
    def platform_xy(self) -> np.ndarray:
        return self.regions[self.platform.region].c

    @property
    def platform_top_z(self) -> float:
        """Height of the platform's (or hoop's) upper end."""
        return self.table_z + self.platform.height

    def region_point(self, name: str) -> np.ndarray:
        """Centre (3,) of a cube lying in the middle of region ``name``."""
        return np.array([*self.regions[name].c, self.cube_z])

    def on_platform_point(self) -> np.ndarray:
        """Centre (3,) of a cube standing on the upright platform."""
        return np.array([*self.platform_xy, self.platform_top_z + self.cube_size / 2])

    def hoop_drop_point(self) -> np.ndarray:
        """Gripper (cube centre) position (3,) from which a cube is dropped into the hoop."""
        return np.array([*self.platform_xy, self.platform_top_z + self.cube_size / 2
                         + HOOP_DROP_CLEARANCE_M])

    # ------------------------------------------------------------------ workspace area
    def inside_workspace(self, xy: np.ndarray) -> np.ndarray:
        """(n,) bool: table points (n, 2) inside the workspace polygon."""
        return point_in_polygon(np.atleast_2d(xy), self.workspace_xy)

    def targets(self) -> dict[str, np.ndarray]:
        """Every gripper position (3,) the five tasks need, by name."""
        s = self.cube_size
        out = {}
        for name in REGION_NAMES:
            p = self.region_point(name)
            out[f"cube in {name}"] = p
            if name != self.platform.region:
                out[f"cube on a cube in {name}"] = p + [0.0, 0.0, s]
        out["cube on the platform"] = self.on_platform_point()
        out["above the hoop"] = self.hoop_drop_point()
        out["home"] = np.asarray(self.home, dtype=np.float64)
        return out

    def to_dict(self) -> dict[str, Any]:
        return {"format": FORMAT, "version": VERSION,
                "frame": "robot base frame: x forward, y to the robot's left, z up; metres",
                "table_z": self.table_z, "cube_size": self.cube_size,
                "workspace": self.workspace_xy.tolist(),
                "regions": {k: {"shape": r.shape, "center": list(r.center), "size": r.size}
                            for k, r in self.regions.items()},
                "platform": {"region": self.platform.region,
                             "bottom_diameter": self.platform.bottom_diameter,
                             "top_diameter": self.platform.top_diameter,
                             "height": self.platform.height, "wall": self.platform.wall},
                "home": list(self.home)}


def point_in_polygon(P: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """(n,) bool: even-odd rule for points P (n, 2) and a polygon (k, 2) given in order."""
    A, B = poly, np.roll(poly, -1, axis=0)
    px, py = P[:, 0:1], P[:, 1:2]
    straddle = (A[:, 1] > py) != (B[:, 1] > py)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_cross = (B[:, 0] - A[:, 0]) * (py - A[:, 1]) / (B[:, 1] - A[:, 1]) + A[:, 0]
    return (straddle & (px < x_cross)).sum(axis=1) % 2 == 1


def distance_to_polygon(P: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """(n,) distance of points P (n, 2) to the polygon's edges (k, 2), metres."""
    A, B = poly[None], np.roll(poly, -1, axis=0)[None]
    AB = B - A
    t = np.clip(((P[:, None] - A) * AB).sum(-1) / (AB * AB).sum(-1), 0.0, 1.0)
    Q = A + t[..., None] * AB
    return np.linalg.norm(P[:, None] - Q, axis=-1).min(axis=1)


# ---------------------------------------------------------------------- reading, checking

def _number(d: dict[str, Any], key: str, where: str, positive: bool = True) -> float:
    v = d.get(key)
    if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v) \
            or (positive and v <= 0):
        what = "a positive number of metres" if positive else "a number of metres"
        raise UserError(f"{where}: {key!r} = {v!r}; expected {what}")
    return float(v)


def _point(v: Any, n: int, where: str) -> tuple[float, ...]:
    arr = np.asarray(v, dtype=object)
    if arr.shape != (n,) or not all(isinstance(x, int | float) and not isinstance(x, bool)
                                    and np.isfinite(x) for x in arr):
        raise UserError(f"{where}: {v!r}; expected {n} numbers (metres)")
    return tuple(float(x) for x in arr)


def scene_from_dict(d: Any, workspace: Workspace | None = None,
                    where: str = "scene") -> Scene:
    """Build and validate a :class:`Scene` from its JSON document."""
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise UserError(f"{where}: not a task-scene file (expected format {FORMAT!r})")
    if d.get("version") != VERSION:
        raise UserError(f"{where}: task-scene version {d.get('version')!r}; this code reads "
                        f"version {VERSION}")
    ws = workspace if workspace is not None else _default_workspace()
    regions_raw = d.get("regions")
    if not isinstance(regions_raw, dict) or sorted(regions_raw) != sorted(REGION_NAMES):
        got = sorted(regions_raw) if isinstance(regions_raw, dict) else regions_raw
        raise UserError(f"{where}: regions {got!r}; expected exactly {', '.join(REGION_NAMES)}")
    regions = {}
    for name in REGION_NAMES:
        r = regions_raw[name]
        rw = f"{where}: region {name}"
        if not isinstance(r, dict) or r.get("shape") not in SHAPES:
            raise UserError(f"{rw}: shape {r.get('shape') if isinstance(r, dict) else r!r}; "
                            f"expected one of {', '.join(SHAPES)}")
        regions[name] = Region(name, _point(r.get("center"), 2, f"{rw} center"), r["shape"],
                               _number(r, "size", rw))
    pd_ = d.get("platform", {})
    if not isinstance(pd_, dict):
        raise UserError(f"{where}: platform must be an object")
    platform = Platform(region=str(pd_.get("region", "D")),
                        bottom_diameter=_number(pd_, "bottom_diameter", f"{where}: platform"),
                        top_diameter=_number(pd_, "top_diameter", f"{where}: platform"),
                        height=_number(pd_, "height", f"{where}: platform"),
                        wall=_number(pd_, "wall", f"{where}: platform"))
    if platform.region not in regions:
        raise UserError(f"{where}: platform region {platform.region!r}; expected one of "
                        f"{', '.join(REGION_NAMES)}")
    poly_raw = d.get("workspace", "lower keypose ring")
    if poly_raw == "lower keypose ring":
        K = np.asarray(ws.keyposes, dtype=np.float64)
        low = K[np.isclose(K[:, 2], K[:, 2].min())]
        poly = low[:, :2]
    else:
        poly = np.asarray([_point(p, 2, f"{where}: workspace vertex") for p in poly_raw])
        if len(poly) < 3:
            raise UserError(f"{where}: workspace polygon has {len(poly)} vertices, expected >= 3")
    scene = Scene(regions=regions, workspace_xy=poly,
                  table_z=_number(d, "table_z", where, positive=False),
                  cube_size=_number(d, "cube_size", where), platform=platform,
                  home=_point(d.get("home"), 3, f"{where}: home"), source=where)
    validate_scene(scene, ws, where)
    return scene


def validate_scene(scene: Scene, workspace: Workspace, where: str = "scene") -> None:
    """Refuse overlapping regions, regions outside the workspace and unreachable targets."""
    names = list(scene.regions)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            if regions_overlap(scene.regions[a], scene.regions[b]):
                raise UserError(f"{where}: regions {a} and {b} overlap; expected disjoint "
                                "regions on the table")
    s = scene.cube_size
    for name, r in scene.regions.items():
        if r.size < s:
            raise UserError(f"{where}: region {name} ({r.size:.3f} m) is smaller than a cube "
                            f"({s:.3f} m)")
        out = ~scene.inside_workspace(r.outline())
        if out.any():
            raise UserError(f"{where}: region {name} leaves the workspace area (e.g. at "
                            f"{r.outline()[out][0].round(3).tolist()}); expected it inside the "
                            "robot's lower keypose ring")
    pr = scene.regions[scene.platform.region]
    if pr.shape != "circle" or pr.size + 1e-9 < 2 * scene.platform.footprint_radius:
        raise UserError(f"{where}: region {pr.name} must be a circle of diameter >= "
                        f"{2 * scene.platform.footprint_radius:.3f} m to hold the platform")
    if scene.platform.top_diameter < np.sqrt(2) * s:
        raise UserError(f"{where}: platform top ({scene.platform.top_diameter} m) cannot hold "
                        f"a {s} m cube")
    targets = scene.targets()
    pts = np.array(list(targets.values()))
    ok = np.asarray(workspace.contains(pts), dtype=bool)
    if not ok.all():
        bad = [k for k, o in zip(targets, ok, strict=True) if not o]
        p = targets[bad[0]]
        raise UserError(f"{where}: unreachable target {bad[0]!r} at {p.round(3).tolist()} "
                        f"({len(bad)} of {len(pts)} unreachable); expected every target inside "
                        "the robot workspace with the gripper pointing down")


_WS: list[Workspace] = []


def _default_workspace() -> Workspace:
    if not _WS:
        _WS.append(default_workspace())
    return _WS[0]


def load_scene(path: str | os.PathLike[str] | None = None,
               workspace: Workspace | None = None) -> Scene:
    """Read and validate a scene file (default: the study's scene, ``data/scene.json``)."""
    path = Path(path) if path is not None else DEFAULT_SCENE
    if not path.is_file():
        raise UserError(f"{path}: no such scene file")

    return scene_from_dict(read_json(path), workspace, str(path))
