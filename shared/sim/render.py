"""Camera images of the simulated lab, rendered at the camera robot's TRUE pose.

Geometry: every visible surface is a planar polygon in the world frame — floor regions
(z = 0), hazard regions and their step-edge stripes, walls / closed doors / furniture /
other robots as extruded prisms (sides + top), open doors as a vertical quad filling the
opening (the goal cue), people as 10-sided vertical prisms. Polygons are clipped against
the near plane (optical depth ≥ `NEAR_M`) in the world frame — depth is affine in the
world point, so the cut is exact — and then projected with
`CameraModel.world_to_pixels` (the calibration's K and T_cam; lens distortion is not
rendered). Visibility: floor-level polygons are painted first in a fixed order (floor,
hazards, stripes); every solid is then drawn with a per-pixel depth test on inverse depth
(exact for planar faces, since 1/z is affine in (u, v)), which is the painter's
algorithm made order-independent: a person behind a wall stays hidden, a person in
front of a long wall stays visible. Prism side faces facing away from the camera are
culled.

Appearance: each class has one colour (PALETTE, OpenCV HSV), with Lambert-like shading
that changes only the brightness, so the pixel interpreter can segment by hue and
saturation. Then Gaussian blur, additive pixel noise and JPEG (quality from the
scenario, default 80). Deterministic for a given scenario seed and frame index.

Never used by the server: only SimulatedRobot.capture_frame and debugging tools call it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from shapely.geometry import LineString, Polygon
from shapely.geometry.polygon import orient
from shapely.ops import unary_union

from shared.geometry.camera import CameraCalibration, CameraModel
from shared.sim.scenario import Scenario, load_scenario
from shared.sim.world import World, box_footprint, static_obstacles

NEAR_M = 0.05
_DEPTH_EPS = np.float32(1.002)

#: Colour classes as OpenCV HSV (H 0-179, S 0-255, V 0-255 at full light). The pixel
#: interpreter's table (services/scene/backends/pixels.py) is written independently and
#: a test checks the two agree.
PALETTE: dict[str, tuple[int, int, int]] = {
    "background": (0, 0, 170),     # ceiling / beyond the walls: neutral grey
    "wall": (20, 14, 228),         # off-white
    "floor": (105, 70, 190),       # pale blue-grey
    "hazard": (0, 0, 48),          # stairwell: dark
    "hazard_edge": (0, 0, 14),     # step edges: darker stripes
    "door_open": (60, 210, 205),   # green opening: the goal cue
    "door_closed": (12, 170, 150), # brown leaf
    "person": (170, 200, 215),     # red-magenta
    "chair": (28, 220, 230),       # yellow
    "cabinet": (140, 150, 175),    # violet
    "table": (86, 200, 175),       # teal
    "box": (116, 225, 205),        # blue
    "robot": (0, 0, 135),          # neutral mid grey (not a perception class)
}

#: Light direction on the floor plane (unit); vertical faces get 0.70-1.0 brightness.
_LIGHT = np.array([0.6, 0.8])


def _bgr(cls: str, shade: float = 1.0) -> tuple[int, int, int]:
    h, s, v = PALETTE[cls]
    px = np.array([[[h, s, int(round(v * shade))]]], dtype=np.uint8)
    b, g, r = cv2.cvtColor(px, cv2.COLOR_HSV2BGR)[0, 0]
    return int(b), int(g), int(r)


@dataclass(frozen=True)
class Face:
    """One planar polygon, (N, 3) world points, drawn in one colour."""

    points: np.ndarray
    colour: tuple[int, int, int]
    floor_layer: bool = False
    #: For one-sided faces: outward normal (nx, ny, nz) and a point on the plane.
    normal: tuple[float, float, float] | None = None


def prism_faces(ring: list[tuple[float, float]], z0: float, z1: float, cls: str) -> list[Face]:
    """Side and top faces of a vertical prism over a floor ring (any orientation)."""
    poly = orient(Polygon(ring), sign=1.0)
    pts = [(float(x), float(y)) for x, y in list(poly.exterior.coords)[:-1]]
    faces = _side_faces(pts, z0, z1, cls)
    top = np.array([[x, y, z1] for x, y in pts])
    faces.append(Face(top, _bgr(cls, 1.0), normal=(0.0, 0.0, 1.0)))
    return faces


def _side_faces(pts: list[tuple[float, float]], z0: float, z1: float, cls: str) -> list[Face]:
    """Vertical faces along a ring oriented with the solid on its left (CCW exterior,
    CW holes), each with its outward normal for back-face culling."""
    faces = []
    for (x0, y0), (x1, y1) in zip(pts, pts[1:] + pts[:1], strict=True):
        dx, dy = x1 - x0, y1 - y0
        n = math.hypot(dx, dy)
        if n < 1e-9:
            continue
        nx, ny = dy / n, -dx / n  # outward for a CCW ring
        shade = 0.70 + 0.30 * abs(nx * _LIGHT[0] + ny * _LIGHT[1])
        quad = np.array([[x0, y0, z0], [x1, y1, z0], [x1, y1, z1], [x0, y0, z1]])
        faces.append(Face(quad, _bgr(cls, shade), normal=(nx, ny, 0.0)))
    return faces


def _floor_face(ring: list[tuple[float, float]], cls: str) -> Face:
    return Face(np.array([[x, y, 0.0] for x, y in ring], dtype=float), _bgr(cls), floor_layer=True)


def _ring(geom: Polygon) -> list[tuple[float, float]]:
    return [(float(x), float(y)) for x, y in list(geom.exterior.coords)[:-1]]


def static_faces(scenario: Scenario) -> list[Face]:
    """All faces that do not move: floor, hazards, walls, doors, furniture."""
    faces: list[Face] = [_floor_face(f.polygon, "floor") for f in scenario.floor]
    for hz in scenario.hazards:
        faces.append(_floor_face(hz.polygon, "hazard"))
        region = Polygon(hz.polygon)
        c, s = math.cos(hz.descend_heading), math.sin(hz.descend_heading)
        minx, miny, maxx, maxy = region.bounds
        span = math.hypot(maxx - minx, maxy - miny)
        cx, cy = region.centroid.x, region.centroid.y
        k = -span
        while k <= span:
            # A thin strip across the descent direction at distance k from the centroid.
            px, py = cx + c * k, cy + s * k
            strip = LineString([(px - s * span, py + c * span), (px + s * span, py - c * span)]).buffer(0.03, cap_style="flat")
            cut = strip.intersection(region)
            for g in getattr(cut, "geoms", [cut]):
                if isinstance(g, Polygon) and not g.is_empty and g.area > 1e-4:
                    faces.append(_floor_face(_ring(g), "hazard_edge"))
            k += hz.step_depth
    obstacles = static_obstacles(scenario)
    # Walls are extruded from the union of their footprints, so that overlapping wall
    # ends leave no internal faces to fight over. Their tops are never drawn (walls are
    # taller than any robot camera).
    for height in sorted({o.height for o in obstacles if o.kind == "wall"}):
        merged = unary_union([o.footprint for o in obstacles if o.kind == "wall" and o.height == height])
        for poly in getattr(merged, "geoms", [merged]):
            poly = orient(poly.simplify(1e-6), sign=1.0)  # drop collinear vertices: no seams
            for ring in [poly.exterior, *poly.interiors]:
                faces += _side_faces([(float(x), float(y)) for x, y in list(ring.coords)[:-1]], 0.0, height, "wall")
    for obs in obstacles:
        if obs.kind == "wall":
            continue
        if obs.kind == "door":
            cls = "door_closed"
        else:
            cls = next(o for o in scenario.objects if o.name == obs.name).colour_class
        faces += prism_faces(_ring(obs.footprint), 0.0, obs.height, cls)
    wall_h = max((w.height for w in scenario.walls), default=2.5)
    for d in scenario.doors:
        (x0, y0), (x1, y1) = d.segment
        if d.open:
            quad = np.array([[x0, y0, 0.0], [x1, y1, 0.0], [x1, y1, d.height], [x0, y0, d.height]])
            faces.append(Face(quad, _bgr("door_open")))
        if d.height < wall_h:
            lintel = LineString(d.segment).buffer(0.06, cap_style="flat")
            faces += prism_faces(_ring(lintel), d.height, wall_h, "wall")
    return faces


class FrameRenderer:
    """Renders one camera robot's view. Build once per run; call per frame."""

    def __init__(self, scenario: Scenario, robot_id: str, calibration: CameraCalibration | None = None) -> None:
        self.scenario = scenario
        self.robot_id = robot_id
        self.calibration = calibration or scenario.robot(robot_id).camera_calibration
        self.model = CameraModel(self.calibration)
        self.faces = static_faces(scenario)
        w, h = self.calibration.width, self.calibration.height
        self._u = (np.arange(w, dtype=np.float32) + 0.5)[None, :]
        self._v = (np.arange(h, dtype=np.float32) + 0.5)[:, None]
        self._background = np.array(_bgr("background"), dtype=np.uint8)
        opts = scenario.rendering
        bank_rng = np.random.default_rng(np.random.SeedSequence([scenario.seed, 7]))
        self._noise_bank = [
            (bank_rng.standard_normal((h, w, 3)) * opts.pixel_noise_sigma).astype(np.int16) for _ in range(3)
        ] if opts.pixel_noise_sigma > 0 else []

    # -- public ---------------------------------------------------------------------

    def render(self, world: World, *, pose: tuple[float, float, float] | None = None, frame_index: int = 0,
               clean: bool = False) -> np.ndarray:
        """BGR image (H, W, 3) of the scene from the camera robot at `pose` (default: its
        true pose). `clean` skips blur and noise (for tests of pure geometry)."""
        pose = pose or world.true_pose(self.robot_id)
        faces = self.faces + self._dynamic_faces(world)
        img = self._rasterise(faces, pose)
        if clean:
            return img
        opts = self.scenario.rendering
        if opts.blur_sigma > 0:
            img = cv2.GaussianBlur(img, (0, 0), opts.blur_sigma)
        if self._noise_bank:
            rng = np.random.default_rng(np.random.SeedSequence([self.scenario.seed, 11, frame_index]))
            noise = self._noise_bank[int(rng.integers(len(self._noise_bank)))]
            noise = np.roll(noise, (int(rng.integers(noise.shape[0])), int(rng.integers(noise.shape[1]))), axis=(0, 1))
            img = np.clip(img.astype(np.int16) + noise, 0, 255).astype(np.uint8)
        return img

    def render_jpeg(self, world: World, *, pose: tuple[float, float, float] | None = None, frame_index: int = 0) -> bytes:
        img = self.render(world, pose=pose, frame_index=frame_index)
        return encode_jpeg(img, self.scenario.rendering.jpeg_quality)

    # -- internals ------------------------------------------------------------------

    def _dynamic_faces(self, world: World) -> list[Face]:
        faces: list[Face] = []
        for p in world.pedestrians():
            if not p.present:
                continue
            ring = [(p.x + p.radius * math.cos(a), p.y + p.radius * math.sin(a))
                    for a in np.linspace(0.0, 2 * math.pi, 10, endpoint=False)]
            faces += prism_faces(ring, 0.0, p.height, "person")
        for rid in world.robot_ids:
            if rid == self.robot_id:
                continue
            x, y, th = world.true_pose(rid)
            r = world.footprint_radius(rid)
            fp = box_footprint((x, y), (2 * r * 0.95, 2 * r * 0.7), th)
            faces += prism_faces(_ring(fp), 0.0, 0.3, "robot")
        return faces

    def _camera_world(self, pose: tuple[float, float, float]) -> np.ndarray:
        return CameraModel.body_to_world(self.model.t_body_cam[None, :], pose)[0]

    def _rasterise(self, faces: list[Face], pose: tuple[float, float, float]) -> np.ndarray:
        cal = self.calibration
        h, w = cal.height, cal.width
        img = np.empty((h, w, 3), dtype=np.uint8)
        img[:] = self._background
        zinv = np.zeros((h, w), dtype=np.float32)  # inverse optical depth; 0 = nothing
        cam = self._camera_world(pose)
        visible = [f for f in faces if f.normal is None or self._faces_camera(f, cam)]
        if not visible:
            return img
        counts = [len(f.points) for f in visible]
        allpts = np.concatenate([f.points for f in visible])
        _, depth = self.model.world_to_pixels(allpts, pose)
        start = 0
        for face, n in zip(visible, counts, strict=True):
            d = depth[start:start + n]
            pts = face.points
            start += n
            if float(d.max()) <= NEAR_M:
                continue
            if float(d.min()) < NEAR_M:
                pts, d = _clip_near(pts, d)
                if len(pts) < 3:
                    continue
            uv, dd = self.model.world_to_pixels(pts, pose)
            self._fill(img, zinv, uv, 1.0 / dd, face)
        return img

    @staticmethod
    def _faces_camera(face: Face, cam: np.ndarray) -> bool:
        assert face.normal is not None
        n = np.asarray(face.normal)
        return float(n @ (cam - face.points[0])) > 0.0

    def _fill(self, img: np.ndarray, zinv: np.ndarray, uv: np.ndarray, iz: np.ndarray, face: Face) -> None:
        h, w = zinv.shape
        u0 = max(int(math.floor(uv[:, 0].min())), 0)
        u1 = min(int(math.ceil(uv[:, 0].max())), w)
        v0 = max(int(math.floor(uv[:, 1].min())), 0)
        v1 = min(int(math.ceil(uv[:, 1].max())), h)
        if u1 <= u0 or v1 <= v0:
            return
        # 1/z = a·u + b·v + c over the face's plane (least squares over its vertices).
        A = np.column_stack([uv, np.ones(len(uv))])
        coef, _, rank, _ = np.linalg.lstsq(A, iz, rcond=None)
        if rank < 3:
            return
        mask = np.zeros((v1 - v0, u1 - u0), dtype=np.uint8)
        pix = np.round((uv - 0.5 - [u0, v0]) * 16.0).astype(np.int64)
        pix = np.clip(pix, -(2**30), 2**30).astype(np.int32)
        cv2.fillPoly(mask, [pix.reshape(-1, 1, 2)], 1, lineType=cv2.LINE_8, shift=4)
        sel = mask.astype(bool)
        if not sel.any():
            return
        plane = (coef[0] * self._u[:, u0:u1] + coef[1] * self._v[v0:v1, :] + coef[2]).astype(np.float32)
        # Rasterised edge pixels extrapolate the plane past the face; for faces seen at a
        # grazing angle that would put them nearer than they are. Clamp to the face.
        np.clip(plane, np.float32(iz.min()), np.float32(iz.max()), out=plane)
        zview = zinv[v0:v1, u0:u1]
        if not face.floor_layer:
            # Strictly nearer by a relative margin: faces meeting at a shared edge keep
            # the one drawn first there instead of flickering along the seam.
            # The margin of one pixel's worth of the face's own depth gradient keeps a
            # face seen at a grazing angle from winning on its (extrapolated) edge pixels.
            grad = np.float32(math.hypot(coef[0], coef[1]))
            sel &= plane > zview * _DEPTH_EPS + grad
        zview[sel] = plane[sel]
        img[v0:v1, u0:u1][sel] = face.colour


def _clip_near(pts: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sutherland-Hodgman against depth ≥ NEAR_M (depth is affine in the world point)."""
    out_p, out_d = [], []
    n = len(pts)
    for i in range(n):
        p, q = pts[i], pts[(i + 1) % n]
        dp, dq = d[i], d[(i + 1) % n]
        if dp >= NEAR_M:
            out_p.append(p)
            out_d.append(dp)
        if (dp >= NEAR_M) != (dq >= NEAR_M):
            f = (NEAR_M - dp) / (dq - dp)
            out_p.append(p + f * (q - p))
            out_d.append(NEAR_M)
    if not out_p:
        return np.zeros((0, 3)), np.zeros(0)
    return np.array(out_p), np.array(out_d)


def encode_jpeg(img: np.ndarray, quality: int = 80) -> bytes:
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise RuntimeError("cv2.imencode failed")
    return buf.tobytes()


def save_preview_frames(scenario: str | Scenario, out_dir: str | Path, times: list[float],
                        *, robot_id: str | None = None, drive: tuple[float, float] = (0.0, 0.0)) -> list[Path]:
    """Render the camera robot's view at the given simulated times to PNG files (for
    looking at). The robots drive the constant command `drive` meanwhile."""
    sc = load_scenario(scenario) if not isinstance(scenario, Scenario) else scenario
    world = World(sc)
    rid = robot_id or next(r.id for r in sc.robots if r.camera)
    renderer = FrameRenderer(sc, rid)
    for r in world.robot_ids:
        world.set_command(r, *drive)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for k, t in enumerate(sorted(times)):
        world.step_to(t)
        jpeg = renderer.render_jpeg(world, frame_index=k)
        img = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
        assert img is not None
        path = out / f"{sc.name}_{rid}_t{t:06.2f}.png"
        cv2.imwrite(str(path), img)
        paths.append(path)
    return paths
