"""Pinhole camera model, mounting extrinsics and the floor-plane homography H_fp.

Frames (stated once, used everywhere):
- world: planar map frame, z up, metres. Robot pose (x, y, θ) is in this frame.
- body: origin on the floor under the robot's centre, x forward, y left, z up.
- camera (optical): z along the optical axis, x right in the image, y down.

Pixels are (u, v) with u to the right and v down, origin at the top-left pixel corner.
`K` is the usual 3x3 intrinsic matrix. The extrinsics `T_cam` place the camera in the
body frame: position (x, y, z) and yaw / pitch / roll, pitch positive tilting the optical
axis toward the floor. H_fp (pixel → body floor point) is derived from K and T_cam, never
typed by hand, so a calibration change cannot leave a stale homography behind.

Lens distortion: image pixels ("real" pixels, as the VLM reports them) are mapped to
"ideal" pixels (undistorted, same K) with cv2.undistortPoints before any floor
projection; every straight-line argument (horizon clipping, the homography) is made in
ideal pixels. Without distortion coefficients real and ideal pixels coincide.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import cv2
import numpy as np
import shapely
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

# Optical axes expressed in the body frame for a level, forward-looking camera.
_OPTICAL_TO_BODY = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


class CalibrationError(ValueError):
    """A camera calibration is unusable; `field` names what is wrong."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field


class CameraCalibration(BaseModel):
    """One camera's calibration as written in YAML (see config/cameras/go2_front.yaml)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    camera_id: str = "front"
    width: int = Field(default=640, gt=0)
    height: int = Field(default=480, gt=0)
    fx: float = Field(default=500.0, gt=0)
    fy: float = Field(default=500.0, gt=0)
    cx: float = 320.0
    cy: float = 240.0
    #: OpenCV distortion coefficients (k1, k2, p1, p2[, k3]); empty for none.
    distortion: tuple[float, ...] = ()
    #: Camera position in the body frame, metres.
    mount_xyz: tuple[float, float, float] = (0.25, 0.0, 0.40)
    #: Camera yaw, pitch (positive looks down), roll in the body frame, radians.
    mount_ypr: tuple[float, float, float] = (0.0, 0.35, 0.0)
    #: Farthest floor distance that projection may return, metres.
    max_range_m: float = Field(default=8.0, gt=0)

    @model_validator(mode="after")
    def _sees_floor(self) -> CameraCalibration:
        if self.mount_xyz[2] <= 0.0:
            raise CalibrationError("mount_xyz", f"camera height must be above the floor, got z={self.mount_xyz[2]}")
        if len(self.distortion) not in (0, 4, 5, 8):
            raise CalibrationError("distortion", f"expected 0, 4, 5 or 8 coefficients, got {len(self.distortion)}")
        model = CameraModel(self)
        # The bottom image row must look at the floor, or no obstacle can be placed.
        _, ok = model.pixels_to_floor_body(np.array([[self.cx, self.height - 1.0]]))
        if not bool(ok[0]):
            raise CalibrationError(
                "mount_ypr",
                "the camera cannot see the floor: the bottom image row points at or above the horizon",
            )
        return self


@dataclass(frozen=True)
class CameraModel:
    """Projection between world points, pixels and the floor plane."""

    calibration: CameraCalibration

    @cached_property
    def K(self) -> np.ndarray:
        c = self.calibration
        return np.array([[c.fx, 0.0, c.cx], [0.0, c.fy, c.cy], [0.0, 0.0, 1.0]])

    @cached_property
    def K_inv(self) -> np.ndarray:
        return np.linalg.inv(self.K)

    @cached_property
    def R_body_cam(self) -> np.ndarray:
        """Rotation taking camera-optical vectors to the body frame."""
        yaw, pitch, roll = self.calibration.mount_ypr
        cz, sz = math.cos(yaw), math.sin(yaw)
        cy, sy = math.cos(pitch), math.sin(pitch)
        cx, sx = math.cos(roll), math.sin(roll)
        rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1.0]])
        ry = np.array([[cy, 0, sy], [0, 1.0, 0], [-sy, 0, cy]])
        rx = np.array([[1.0, 0, 0], [0, cx, -sx], [0, sx, cx]])
        return rz @ ry @ rx @ _OPTICAL_TO_BODY

    @cached_property
    def t_body_cam(self) -> np.ndarray:
        return np.array(self.calibration.mount_xyz, dtype=float)

    @cached_property
    def H_floor_to_pixel(self) -> np.ndarray:
        """Homography taking body-floor points (x, y, 1) to homogeneous pixels."""
        r_cb = self.R_body_cam.T
        m = np.column_stack([r_cb[:, 0], r_cb[:, 1], -r_cb @ self.t_body_cam])
        return self.K @ m

    @cached_property
    def H_fp(self) -> np.ndarray:
        """Floor-plane homography H_fp: homogeneous pixel → body-floor point (paper eq. 5)."""
        return np.linalg.inv(self.H_floor_to_pixel)

    # -- body frame -----------------------------------------------------------------

    def body_to_pixels(self, points_body: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) body points → (N, 2) pixels and (N,) depth along the optical axis."""
        p = np.asarray(points_body, dtype=float).reshape(-1, 3)
        cam = (p - self.t_body_cam) @ self.R_body_cam  # = R_cb (p - t) per row
        depth = cam[:, 2]
        safe = np.where(np.abs(depth) < 1e-9, 1e-9, depth)
        uv = (cam[:, :2] / safe[:, None]) * [self.calibration.fx, self.calibration.fy]
        uv += [self.calibration.cx, self.calibration.cy]
        if self.calibration.distortion:
            front = depth > 1e-9
            if np.any(front):
                uv[front] = self.distort_pixels(uv[front])
        return uv, depth

    # -- lens distortion ------------------------------------------------------------

    @cached_property
    def dist_coeffs(self) -> np.ndarray | None:
        d = self.calibration.distortion
        return np.array(d, dtype=float) if d else None

    def undistort_pixels(self, uv: np.ndarray) -> np.ndarray:
        """(N, 2) image pixels → (N, 2) ideal pixels (identity without distortion)."""
        uv = np.asarray(uv, dtype=float).reshape(-1, 2)
        if self.dist_coeffs is None or len(uv) == 0:
            return uv
        out = cv2.undistortPoints(uv.reshape(-1, 1, 2), self.K, self.dist_coeffs, P=self.K)
        return out.reshape(-1, 2).astype(float)

    def distort_pixels(self, uv_ideal: np.ndarray) -> np.ndarray:
        """(N, 2) ideal pixels → (N, 2) image pixels (inverse of `undistort_pixels`)."""
        uv = np.asarray(uv_ideal, dtype=float).reshape(-1, 2)
        if self.dist_coeffs is None or len(uv) == 0:
            return uv
        c = self.calibration
        xn = np.column_stack([(uv[:, 0] - c.cx) / c.fx, (uv[:, 1] - c.cy) / c.fy, np.ones(len(uv))])
        out, _ = cv2.projectPoints(xn.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), self.K, self.dist_coeffs)
        return out.reshape(-1, 2).astype(float)

    def pixel_rays_body(self, uv: np.ndarray) -> np.ndarray:
        """(N, 2) pixels → (N, 3) unit ray directions in the body frame."""
        uv = np.asarray(uv, dtype=float).reshape(-1, 2)
        h = np.column_stack([uv, np.ones(len(uv))])
        d = (h @ self.K_inv.T) @ self.R_body_cam.T
        return d / np.linalg.norm(d, axis=1, keepdims=True)

    def pixels_to_floor_body(self, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 2) pixels → (N, 2) floor points in the body frame and a validity mask.

        A pixel is invalid when its ray points at or above the horizon, or meets the
        floor farther than `max_range_m` (shallow rays there carry no usable range).
        Distorted pixels are undistorted first.
        """
        return self.ideal_pixels_to_floor_body(self.undistort_pixels(uv))

    def ideal_pixels_to_floor_body(self, uv_ideal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Like `pixels_to_floor_body`, for pixels that are already undistorted."""
        rays = self.pixel_rays_body(uv_ideal)
        down = rays[:, 2] < -1e-6
        s = np.where(down, -self.t_body_cam[2] / np.where(down, rays[:, 2], -1.0), 0.0)
        pts = self.t_body_cam[None, :2] + s[:, None] * rays[:, :2]
        ok = down & (np.hypot(pts[:, 0], pts[:, 1]) <= self.calibration.max_range_m)
        return np.where(ok[:, None], pts, np.nan), ok

    def horizon_v(self, u: float | None = None) -> float:
        """Image row of the horizon at column u (rows above it never see the floor).

        Exact in ideal pixels (the horizon is the line where a ray is parallel to the
        floor, tilted when the camera rolls); with distortion the row is mapped back to
        image pixels at that column.
        """
        u = self.calibration.cx if u is None else float(u)
        a, b, c = self.horizon_line
        v = -(a * u + c) / b
        if self.dist_coeffs is not None:
            return float(self.distort_pixels(np.array([[u, v]]))[0, 1])
        return float(v)

    @cached_property
    def horizon_line(self) -> tuple[float, float, float]:
        """(a, b, c) with a·u + b·v + c > 0 exactly for ideal pixels whose ray meets the floor.

        The z component of a pixel's body-frame ray is linear in (u, v, 1); it is zero on
        the horizon and negative below it. Normalised so that (a, b) is a unit vector, the
        value is the signed distance to the horizon in pixels.
        """
        row = -(self.R_body_cam @ self.K_inv)[2]
        n = math.hypot(row[0], row[1])
        if n < 1e-12:
            # Optical axis vertical: the horizon is at infinity in the image.
            return (0.0, 1.0, 1e12) if row[2] > 0 else (0.0, 1.0, -1e12)
        return (float(row[0] / n), float(row[1] / n), float(row[2] / n))

    @cached_property
    def forward_axis_body(self) -> np.ndarray:
        """Unit floor direction the camera looks along (its yaw in the body frame)."""
        yaw = self.calibration.mount_ypr[0]
        return np.array([math.cos(yaw), math.sin(yaw)])

    def floor_clip_region_ideal(self, margin_px: float = 1.0) -> shapely.Polygon:
        """Ideal-pixel region whose floor projection is finite, in front, and no farther
        than `max_range_m` along the camera's forward axis (clipped to the image).

        Clipping an image polygon to this convex region before applying H_fp keeps the
        projection a proper polygon: a homography maps segments that do not cross the
        horizon to segments.
        """
        return self._clip_region(margin_px)

    def _clip_region(self, margin_px: float) -> shapely.Polygon:
        key = round(float(margin_px), 6)
        cache = self.__dict__.setdefault("_clip_cache", {})
        if key in cache:
            return cache[key]
        image = self.image_region_ideal
        minx, miny, maxx, maxy = image.bounds
        big = 10.0 * max(maxx - minx, maxy - miny, 1.0)
        # Half-plane below the horizon (by margin).
        a, b, c = self.horizon_line
        region = image.intersection(_half_plane(a, b, c - margin_px, (minx + maxx) / 2, (miny + maxy) / 2, big))
        # Half-plane of pixels whose floor point lies within max range along the forward
        # axis: f·x(p) ≤ f·t + R with x(p) = (H p)[:2] / (H p)[2] and (H p)[2] > 0 below
        # the horizon once the sign is fixed, which is linear in p.
        h = self.H_fp
        sign = 1.0 if (h[2] @ np.array([self.calibration.cx, self.calibration.height - 1.0, 1.0])) > 0 else -1.0
        f = self.forward_axis_body
        lim = float(f @ self.t_body_cam[:2]) + self.calibration.max_range_m
        line = sign * (lim * h[2] - f[0] * h[0] - f[1] * h[1])
        n = math.hypot(line[0], line[1])
        if n > 1e-12:
            region = region.intersection(
                _half_plane(line[0] / n, line[1] / n, line[2] / n, (minx + maxx) / 2, (miny + maxy) / 2, big)
            )
        if not isinstance(region, shapely.Polygon):
            region = shapely.Polygon()
        shapely.prepare(region)
        cache[key] = region
        return region

    @cached_property
    def image_region_ideal(self) -> shapely.Polygon:
        """The image rectangle in ideal pixels (densified and undistorted with distortion)."""
        c = self.calibration
        w, h = float(c.width), float(c.height)
        if self.dist_coeffs is None:
            return shapely.box(0.0, 0.0, w, h)
        t = np.linspace(0.0, 1.0, 17)[:-1]
        ring = np.concatenate([
            np.column_stack([t * w, np.zeros_like(t)]),
            np.column_stack([np.full_like(t, w), t * h]),
            np.column_stack([w - t * w, np.full_like(t, h)]),
            np.column_stack([np.zeros_like(t), h - t * h]),
        ])
        poly = shapely.Polygon(self.undistort_pixels(ring))
        return poly if poly.is_valid else shapely.make_valid(poly).convex_hull

    def ideal_to_floor_body_unchecked(self, uv_ideal: np.ndarray) -> np.ndarray:
        """Apply H_fp to ideal pixels with no validity check (for pre-clipped polygons)."""
        uv = np.asarray(uv_ideal, dtype=float).reshape(-1, 2)
        p = np.column_stack([uv, np.ones(len(uv))]) @ self.H_fp.T
        return p[:, :2] / p[:, 2:3]

    @cached_property
    def visible_floor_body(self) -> shapely.Polygon:
        """Floor area the camera sees (below the horizon, within `max_range_m` of the
        body origin), body frame. Empty when the camera sees no floor."""
        region = self._clip_region(1.0)
        if region.is_empty:
            return shapely.Polygon()
        ring = np.asarray(region.exterior.coords)[:-1]
        poly = shapely.Polygon(self.ideal_to_floor_body_unchecked(ring))
        if not poly.is_valid:
            poly = shapely.make_valid(poly).buffer(0)
        disc = shapely.Point(0.0, 0.0).buffer(self.calibration.max_range_m, quad_segs=16)
        out = poly.intersection(disc)
        if not isinstance(out, shapely.Polygon):
            out = shapely.Polygon()
        shapely.prepare(out)
        return out

    # -- world frame ----------------------------------------------------------------

    @staticmethod
    def body_to_world(points: np.ndarray, pose: tuple[float, float, float]) -> np.ndarray:
        x, y, th = pose
        c, s = math.cos(th), math.sin(th)
        p = np.asarray(points, dtype=float)
        out = p.copy()
        out[..., 0] = x + c * p[..., 0] - s * p[..., 1]
        out[..., 1] = y + s * p[..., 0] + c * p[..., 1]
        return out

    @staticmethod
    def world_to_body(points: np.ndarray, pose: tuple[float, float, float]) -> np.ndarray:
        x, y, th = pose
        c, s = math.cos(th), math.sin(th)
        p = np.asarray(points, dtype=float)
        out = p.copy()
        dx, dy = p[..., 0] - x, p[..., 1] - y
        out[..., 0] = c * dx + s * dy
        out[..., 1] = -s * dx + c * dy
        return out

    def world_to_pixels(self, points_world: np.ndarray, pose: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) world points seen from a robot at `pose` → pixels and depth."""
        return self.body_to_pixels(self.world_to_body(np.asarray(points_world, dtype=float).reshape(-1, 3), pose))

    def pixels_to_floor_world(self, uv: np.ndarray, pose: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
        pts, ok = self.pixels_to_floor_body(uv)
        return self.body_to_world(pts, pose), ok


def _half_plane(a: float, b: float, c: float, cu: float, cv: float, size: float) -> shapely.Polygon:
    """Large square covering {a·u + b·v + c ≥ 0} near (cu, cv); (a, b) a unit normal."""
    # Foot of the perpendicular from the centre onto the line, then a square on the
    # positive side.
    d = a * cu + b * cv + c
    fu, fv = cu - d * a, cv - d * b
    tu, tv = -b, a
    pts = [
        (fu + size * tu, fv + size * tv),
        (fu - size * tu, fv - size * tv),
        (fu - size * tu + 2 * size * a, fv - size * tv + 2 * size * b),
        (fu + size * tu + 2 * size * a, fv + size * tv + 2 * size * b),
    ]
    return shapely.Polygon(pts)


# -- YAML calibration files ---------------------------------------------------------


def load_calibration(path: str | os.PathLike[str]) -> CameraCalibration:
    """Read one camera's calibration from YAML (format: config/cameras/go2_front.yaml).

    Keys: `camera_id`, `image: {width, height}`, `K` (3x3, or `fx, fy, cx, cy`),
    optional `distortion` (OpenCV k1, k2, p1, p2[, k3]), `T_cam` (the mount in the body
    frame: `{xyz, ypr}`, or `{matrix}` a 4x4 body←camera-optical transform) and optional
    `max_range_m`. Every error raises CalibrationError naming the offending field.
    """
    try:
        with open(path, encoding="utf-8") as fh:
            doc = yaml.safe_load(fh)
    except OSError as exc:
        raise CalibrationError("path", f"cannot read {path}: {exc}") from exc
    except yaml.YAMLError as exc:
        raise CalibrationError("path", f"{path} is not valid YAML: {exc}") from exc
    return calibration_from_mapping(doc)


def calibration_from_mapping(doc: object) -> CameraCalibration:
    """Build a CameraCalibration from the parsed YAML document (see `load_calibration`)."""
    if not isinstance(doc, dict):
        raise CalibrationError("<root>", f"expected a mapping, got {type(doc).__name__}")
    known = {"camera_id", "image", "K", "fx", "fy", "cx", "cy", "distortion", "T_cam", "max_range_m"}
    extra = sorted(set(doc) - known)
    if extra:
        raise CalibrationError(extra[0], f"unknown key (expected one of {sorted(known)})")
    fields: dict[str, Any] = {}
    if "camera_id" in doc:
        fields["camera_id"] = str(doc["camera_id"])
    image = doc.get("image", {})
    if not isinstance(image, dict) or not {"width", "height"} <= set(image):
        raise CalibrationError("image", "expected {width: int, height: int}")
    fields["width"], fields["height"] = _number(image["width"], "image.width"), _number(image["height"], "image.height")
    if "K" in doc:
        k = _matrix(doc["K"], "K", 3, 3)
        if abs(k[0, 1]) > 1e-9 or abs(k[1, 0]) > 1e-9 or np.any(np.abs(k[2] - [0.0, 0.0, 1.0]) > 1e-9):
            raise CalibrationError("K", "expected [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] (no skew)")
        fields.update(fx=k[0, 0], fy=k[1, 1], cx=k[0, 2], cy=k[1, 2])
    else:
        for name in ("fx", "fy", "cx", "cy"):
            if name not in doc:
                raise CalibrationError("K", f"missing: give K (3x3) or fx, fy, cx, cy (no {name})")
            fields[name] = _number(doc[name], name)
    if doc.get("distortion") is not None:
        d = doc["distortion"]
        if not isinstance(d, list):
            raise CalibrationError("distortion", "expected a list of OpenCV coefficients")
        fields["distortion"] = tuple(_number(x, "distortion") for x in d)
    if "T_cam" not in doc:
        raise CalibrationError("T_cam", "missing: the camera mount in the body frame ({xyz, ypr} or {matrix})")
    t = doc["T_cam"]
    if not isinstance(t, dict):
        raise CalibrationError("T_cam", "expected a mapping {xyz, ypr} or {matrix}")
    if "matrix" in t:
        m = _matrix(t["matrix"], "T_cam.matrix", 4, 4)
        rot = m[:3, :3]
        if np.max(np.abs(rot @ rot.T - np.eye(3))) > 1e-6 or np.linalg.det(rot) < 0:
            raise CalibrationError("T_cam.matrix", "rotation block is not a proper rotation")
        rz_ry_rx = rot @ _OPTICAL_TO_BODY.T
        yaw = math.atan2(rz_ry_rx[1, 0], rz_ry_rx[0, 0])
        pitch = math.asin(max(-1.0, min(1.0, -rz_ry_rx[2, 0])))
        roll = math.atan2(rz_ry_rx[2, 1], rz_ry_rx[2, 2])
        fields["mount_xyz"] = tuple(float(x) for x in m[:3, 3])
        fields["mount_ypr"] = (yaw, pitch, roll)
    else:
        for key in ("xyz", "ypr"):
            v = t.get(key)
            if not isinstance(v, list) or len(v) != 3:
                raise CalibrationError(f"T_cam.{key}", "expected a list of 3 numbers")
        fields["mount_xyz"] = tuple(_number(x, "T_cam.xyz") for x in t["xyz"])
        fields["mount_ypr"] = tuple(_number(x, "T_cam.ypr") for x in t["ypr"])
    if "max_range_m" in doc:
        fields["max_range_m"] = _number(doc["max_range_m"], "max_range_m")
    try:
        return CameraCalibration(**fields)
    except CalibrationError:
        raise
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = ".".join(str(p) for p in err.get("loc", ())) or "<root>"
        ctx = err.get("ctx") or {}
        inner = ctx.get("error")
        if isinstance(inner, CalibrationError):
            raise inner from exc
        raise CalibrationError(loc, err.get("msg", str(exc))) from exc


def _number(x: object, field: str) -> float:
    if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(float(x)):
        raise CalibrationError(field, f"expected a finite number, got {x!r}")
    return float(x)


def _matrix(x: object, field: str, rows: int, cols: int) -> np.ndarray:
    if not isinstance(x, list) or len(x) != rows or any(not isinstance(r, list) or len(r) != cols for r in x):
        raise CalibrationError(field, f"expected a {rows}x{cols} list of lists")
    return np.array([[_number(v, field) for v in r] for r in x], dtype=float)
