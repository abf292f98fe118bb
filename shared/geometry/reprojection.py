"""Ground-plane reprojection error of a detection's contact points, metres.

A contact pixel p = (u, v) maps to the body floor point x(p) = π(H_fp [u, v, 1]ᵀ) with
π(X) = X[:2] / X[2]. The pixel is uncertain by δ = quantisation (±0.5 px) + box jitter
(configurable, default 3 px) in each coordinate. The error bound reported is

    e(p) = max( δ·(‖J[:, 0]‖ + ‖J[:, 1]‖),  max_{corners c of p ± δ} ‖x(c) − x(p)‖ )

where J = ∂x/∂p is the floor homography Jacobian at p. The first term is the
linearised worst case over the δ-square; the second evaluates the homography exactly
at the square's corners, which is the exact worst case (the image of a square under a
homography that does not cross the horizon is a convex quadrilateral, and distance from
x(p) is convex, so its maximum is at a corner). The max of the two guards the
linearisation, which underestimates near the horizon, where ∂x/∂v grows like
range² / (f·h): error grows with range and with shallower viewing angle. A δ-square
that reaches the horizon has no finite bound (inf).

This module never decides what to do with a large error; inflation uses it.
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from shared.geometry.camera import CameraModel


class ReprojectionSettings(BaseModel):
    """Pixel uncertainty of a detection's box edges."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    #: Pixel quantisation, half a pixel either way.
    quantisation_px: float = Field(default=0.5, ge=0.0)
    #: Frame-to-frame jitter of VLM box edges, pixels (one bound per coordinate).
    box_jitter_px: float = Field(default=3.0, ge=0.0)

    @property
    def delta_px(self) -> float:
        return self.quantisation_px + self.box_jitter_px


def floor_jacobian(model: CameraModel, uv_ideal: np.ndarray) -> np.ndarray:
    """(N, 2) ideal pixels → (N, 2, 2) Jacobians ∂(x, y)_floor / ∂(u, v), metres per pixel."""
    uv = np.asarray(uv_ideal, dtype=float).reshape(-1, 2)
    h = model.H_fp
    p = np.column_stack([uv, np.ones(len(uv))])
    X = p @ h.T  # (N, 3)
    w = X[:, 2]
    # ∂(X[:2]/w)/∂p = (H[:2, :2] w − X[:2] ⊗ H[2, :2]) / w²
    num = h[None, :2, :2] * w[:, None, None] - X[:, :2, None] * h[None, 2, None, :2]
    return num / (w * w)[:, None, None]


def reprojection_error_m(model: CameraModel, uv: np.ndarray, settings: ReprojectionSettings) -> np.ndarray:
    """(N, 2) image pixels (as detected, distorted) → (N,) error bounds in metres."""
    uv = np.asarray(uv, dtype=float).reshape(-1, 2)
    n = len(uv)
    d = settings.delta_px
    corners = np.array([[-d, -d], [d, -d], [d, d], [-d, d]])
    allpix = np.concatenate([uv, (uv[:, None, :] + corners[None]).reshape(-1, 2)])
    ideal = model.undistort_pixels(allpix)
    # Corners only need to stay below the horizon: the range limit is a policy for the
    # nominal contact point, not a limit of the homography.
    a, b, c = model.horizon_line
    below = ideal[:, 0] * a + ideal[:, 1] * b + c > 1e-6
    pts = model.ideal_to_floor_body_unchecked(ideal)
    nominal, ok_nom = pts[:n], below[:n]
    corner_pts = pts[n:].reshape(n, 4, 2)
    corner_ok = below[n:].reshape(n, 4).all(axis=1)
    exact = np.linalg.norm(corner_pts - nominal[:, None, :], axis=2).max(axis=1)
    jac = floor_jacobian(model, ideal[:n])
    linear = d * (np.linalg.norm(jac[:, :, 0], axis=1) + np.linalg.norm(jac[:, :, 1], axis=1))
    err = np.maximum(exact, linear)
    return np.where(ok_nom & corner_ok & np.isfinite(err), err, np.inf)
