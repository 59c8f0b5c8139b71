"""Rendering a :class:`foosworld.camera.Camera` view of the MuJoCo table, lens included.

Pipeline, per frame or region of interest (ROI):

1. Render the *undistorted* pinhole image (eq. 3) of a window of undistorted pixel
   coordinates with MuJoCo's OpenGL renderer. The window is the bounding box of the
   undistorted preimage of the requested distorted pixels (barrel λ < 0 needs a window
   larger than the frame). The OpenGL frustum is set directly from f and the principal
   point, so pixel (u, v) of the window samples exactly the ray of ``camera.ray``.
2. Resample with :func:`cv2.remap`: every distorted output pixel takes its value from
   ``camera.undistort`` of itself (eq. 4–5), bilinear for colour, nearest for labels.
3. Apply the camera's effects (:mod:`foosworld.sim.effects`: exposure blur, vignetting,
   white balance) and Gaussian sensor noise from a seeded generator, then JPEG.

The lens is the camera's: the division model of :mod:`foosworld.camera`, or a
Brown–Conrady or fisheye :class:`foosworld.sim.lens.LensCamera` (pixels outside a
fisheye's image circle are dark).

One GL context per renderer; an ROI costs far less than a full frame because only the
geoms whose bounding spheres meet the ROI's frustum are drawn, into a small viewport.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from foosworld.camera import Camera
from foosworld.sim.effects import MAX_SUBFRAMES, CameraEffects, apply_gain, gain_map, jpeg_round_trip
from foosworld.sim.lens import LensCamera, lens_key
from foosworld.sim.scene import TABLE2MJ, Scene

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

import mujoco  # noqa: E402  (MUJOCO_GL must be set first)

NEAR_M = 0.02
FAR_M = 30.0


def _gl_context(width: int, height: int) -> Any:  # the backend's GLContext (egl, osmesa or glfw)
    backend = os.environ.get("MUJOCO_GL", "egl").lower()
    if backend == "egl":
        from mujoco.egl import GLContext
    elif backend == "osmesa":
        from mujoco.osmesa import GLContext  # type: ignore[no-redef]
    else:
        from mujoco.glfw import GLContext  # type: ignore[no-redef]
    return GLContext(width, height)


@dataclass(frozen=True)
class _Maps:
    """Undistortion maps of one camera: for every distorted pixel its undistorted source."""

    key: tuple
    u_src: np.ndarray  # (H, W) float32, undistorted u of each distorted pixel
    v_src: np.ndarray  # (H, W) float32
    window_px: tuple[int, int, int, int]  # full-frame undistorted window (x0, y0, w, h)
    dark: np.ndarray | None = None  # (H, W) bool: pixels the lens does not image (fisheye)


def _camera_key(cam: Camera) -> tuple:
    return (cam.focal_px, tuple(cam.principal_point_px), cam.lam, tuple(cam.image_size_px), lens_key(cam))


_LENS_GRID_PX = 4


def _lens_source_px(cam: LensCamera) -> np.ndarray:
    """Undistorted source (H, W, 2) of every pixel of a non-division lens; NaN where it does not image.

    Exact on a grid every :data:`_LENS_GRID_PX` pixels, bilinear in between (the map is
    smooth: within 0.01 px of the exact one), so a wide lens's map costs a fraction.
    """
    W, H = cam.image_size_px
    g = _LENS_GRID_PX
    gu, gv = np.arange(0, W + 2 * g, g, dtype=float), np.arange(0, H + 2 * g, g, dtype=float)
    uu, vv = np.meshgrid(gu, gv)
    pts = np.stack([uu, vv], axis=-1)
    lens = cam.lens
    f, c = float(cam.focal_px), cam.center_px
    if lens.model == "fisheye":  # clamp to the image circle for the grid; the dark mask is exact
        theta_max = np.radians(lens.max_theta_deg)
        d = (pts - c) / f
        r = np.linalg.norm(d, axis=-1, keepdims=True)
        pts = np.where(r > theta_max, c + d * (theta_max / np.maximum(r, 1e-12)) * f * (1 - 1e-9), pts)
    grid = cam.undistort(pts).astype(np.float32)
    if not np.all(np.isfinite(grid)):
        raise ValueError("the lens folds the image over itself; use a milder distortion")
    fu, fv = np.meshgrid(np.arange(W, dtype=np.float32) / g, np.arange(H, dtype=np.float32) / g)
    src = cv2.remap(grid, fu, fv, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).astype(float)
    if lens.model == "fisheye":
        uu, vv = np.meshgrid(np.arange(W, dtype=float), np.arange(H, dtype=float))
        theta = np.hypot(uu - c[0], vv - c[1]) / f
        ring = (theta > theta_max - 3 * g / f) & (theta <= theta_max)  # cells the clamp bent: exact
        src[ring] = cam.undistort(np.stack([uu[ring], vv[ring]], axis=-1))
        src[theta > theta_max] = np.nan
    return src


class SceneRenderer:
    """Low-level renderer: one GL context, windows of the undistorted pinhole image.

    Parameters
    ----------
    model, scene
        The compiled MuJoCo model and the :class:`Scene` it was built from.
    label_of_geom
        (ngeom,) int label of every model geom (:attr:`Scene.geom_names_labels`).
    """

    def __init__(self, model: mujoco.MjModel, scene: Scene, label_of_geom: np.ndarray) -> None:
        self.model = model
        self.scene = scene
        self.d_w_m = scene.profile.d_w_m
        self._buf_w = int(model.vis.global_.offwidth)
        self._buf_h = int(model.vis.global_.offheight)
        self._gl = _gl_context(64, 64)
        self._gl.make_current()
        self._con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_50.value)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._con)
        self._scn = mujoco.MjvScene(model, maxgeom=max(500, 2 * model.ngeom))
        self._opt = mujoco.MjvOption()
        self._opt.geomgroup[3] = 0  # collision-only geoms
        self._cam = mujoco.MjvCamera()
        mujoco.mjv_defaultFreeCamera(model, self._cam)
        self._label_of_geom = np.asarray(label_of_geom, dtype=np.int32)
        self._scene_objid: np.ndarray | None = None
        self._seg_lut: np.ndarray | None = None
        self._rbound_m = np.asarray(model.geom_rbound, dtype=float).copy()
        self._rbound_m[model.geom_type == mujoco.mjtGeom.mjGEOM_PLANE] = np.inf
        self.last_drawn_geoms = 0

    def close(self) -> None:
        if self._con is not None:
            self._gl.make_current()
            self._con.free()
            self._con = None
            self._gl.free()

    def __del__(self) -> None:  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass

    def _ensure_buffer(self, w: int, h: int) -> None:
        if w > self._buf_w or h > self._buf_h:
            self._buf_w, self._buf_h = max(w, self._buf_w), max(h, self._buf_h)
            mujoco.mjr_resizeOffscreen(self._buf_w, self._buf_h, self._con)
            mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._con)

    def _scene_index(self) -> np.ndarray:
        """Model geom id of every scene geom (the order is fixed for one model/option)."""
        scn = self._scn
        if self._scene_objid is None or len(self._scene_objid) != scn.ngeom:
            geoms = scn.geoms[: scn.ngeom]
            objid = np.array(
                [g.objid if g.objtype == mujoco.mjtObj.mjOBJ_GEOM else -1 for g in geoms], dtype=np.int32
            )
            segid = np.array([g.segid for g in geoms], dtype=np.int32)
            lut = np.zeros(max(int(segid.max(initial=0)) + 2, 1), dtype=np.uint8)
            ok = objid >= 0
            lut[segid[ok] + 1] = self._label_of_geom[objid[ok]]
            self._scene_objid, self._seg_lut = objid, lut
        return self._scene_objid

    def render_window(
        self, data: mujoco.MjData, camera: Camera, window_px: tuple[int, int, int, int], labels: bool = False
    ) -> np.ndarray:
        """Undistorted pinhole pixels ``u ∈ [x0, x0+w)``, ``v ∈ [y0, y0+h)`` of ``camera``.

        Returns the raw buffer, **bottom row first** (OpenGL order): (h, w, 3) uint8 RGB,
        or with ``labels`` the segment-id colours (decode with :meth:`decode_labels`).
        """
        x0, y0, w, h = (int(v) for v in window_px)
        self._ensure_buffer(w, h)
        self._gl.make_current()
        scn = self._scn
        mujoco.mjv_updateScene(
            self.model, data, self._opt, None, self._cam, mujoco.mjtCatBit.mjCAT_ALL.value, scn
        )
        f = float(camera.focal_px)
        u0, v0 = camera.principal_point_px
        R, t = camera.R, camera.tvec
        # Frustum at the near plane, pixel edges at integer ± 0.5 (OpenCV centres).
        xl, xr = (x0 - 0.5 - u0) / f, (x0 + w - 0.5 - u0) / f
        yt, yb = (y0 - 0.5 - v0) / f, (y0 + h - 0.5 - v0) / f  # camera y (down) of top/bottom edges
        pos_mj = TABLE2MJ @ camera.position * self.d_w_m
        fwd_mj = TABLE2MJ @ R[2]  # camera z (optical axis) in table coordinates → world
        up_mj = TABLE2MJ @ (-R[1])
        for k in range(2):
            gc = scn.camera[k]
            gc.pos[:] = pos_mj
            gc.forward[:] = fwd_mj
            gc.up[:] = up_mj
            gc.frustum_near = NEAR_M
            gc.frustum_far = FAR_M
            gc.frustum_center = 0.5 * (xl + xr) * NEAR_M
            gc.frustum_width = 0.5 * (xr - xl) * NEAR_M
            gc.frustum_top = -yt * NEAR_M
            gc.frustum_bottom = -yb * NEAR_M
            gc.orthographic = 0
        self._cull(data, R, t, (xl, xr, yt, yb))
        flags = scn.flags
        flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = int(labels)
        flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = int(labels)
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = int(self.scene.shadows and not labels)
        flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = 0
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        rect = mujoco.MjrRect(0, 0, w, h)
        mujoco.mjr_render(rect, scn, self._con)
        out = np.empty((h, w, 3), np.uint8)
        mujoco.mjr_readPixels(out, None, rect, self._con)
        return out

    def _cull(self, data: mujoco.MjData, R: np.ndarray, t: np.ndarray, edges: tuple[float, ...]) -> None:
        """Stop drawing scene geoms whose bounding sphere misses the window's frustum."""
        objid = self._scene_index()
        xl, xr, yt, yb = edges
        centre_dw = (np.asarray(data.geom_xpos) @ TABLE2MJ) / self.d_w_m
        p = centre_dw @ R.T + t  # (ngeom, 3) camera coordinates, d_w
        rho = self._rbound_m / self.d_w_m
        planes = np.array([[1.0, 0.0, -xl], [-1.0, 0.0, xr], [0.0, 1.0, -yt], [0.0, -1.0, yb]])
        planes /= np.linalg.norm(planes, axis=1, keepdims=True)
        dist = p @ planes.T  # (ngeom, 4), ≥ 0 inside
        visible = np.all(dist >= -rho[:, None], axis=1) & (p[:, 2] > -rho)
        keep = np.ones(len(objid), bool)
        known = objid >= 0
        keep[known] = visible[objid[known]]
        none = mujoco.mjtGeom.mjGEOM_NONE.value
        geoms = self._scn.geoms
        for i in np.flatnonzero(~keep):
            geoms[i].type = none
        self.last_drawn_geoms = int(keep.sum())

    def decode_labels(self, seg_rgb: np.ndarray) -> np.ndarray:
        """Segment-id colours (..., 3) uint8 → labels (...) uint8 (:mod:`foosworld.sim.scene`)."""
        assert self._seg_lut is not None
        ids = seg_rgb[..., 0].astype(np.int32) | (seg_rgb[..., 1].astype(np.int32) << 8)
        ids |= seg_rgb[..., 2].astype(np.int32) << 16
        lut = self._seg_lut
        return lut[np.minimum(ids, len(lut) - 1)]


class CameraRenderer:
    """Distorted, noisy frames and ROIs of one :class:`Camera` (METHOD §4, eq. 3–5).

    Parameters
    ----------
    renderer
        The :class:`SceneRenderer` that owns the GL context.
    camera
        Intrinsics, λ and pose (``table2cam``, t in d_w).
    rng
        Seeded generator for the sensor noise.
    noise_sigma
        Standard deviation of the Gaussian sensor noise, in 8-bit grey levels.
    """

    def __init__(
        self,
        renderer: SceneRenderer,
        camera: Camera,
        rng: np.random.Generator,
        noise_sigma: float = 2.0,
        effects: CameraEffects | None = None,
    ) -> None:
        self.r = renderer
        self.rng = rng
        self.noise_sigma = float(noise_sigma)
        self.effects = effects or CameraEffects()
        self._gain: np.ndarray | None = None
        self._maps: _Maps | None = None
        self._full_maps: tuple[np.ndarray, np.ndarray] | None = None
        self._noise: tuple[np.ndarray, np.ndarray] | None = None
        self.camera = camera

    # -- camera -------------------------------------------------------------------
    @property
    def camera(self) -> Camera:
        return self._camera

    @camera.setter
    def camera(self, cam: Camera) -> None:
        self._camera = cam
        if self._maps is None or self._maps.key != _camera_key(cam):
            self._maps = self._build_maps(cam)
            self._full_maps = None
            self._noise = None
            self._gain = None

    @staticmethod
    def _build_maps(cam: Camera) -> _Maps:
        W, H = cam.image_size_px
        if isinstance(cam, LensCamera) and cam.lens.model != "division":
            src = _lens_source_px(cam)
        else:
            uu, vv = np.meshgrid(np.arange(W, dtype=float), np.arange(H, dtype=float))
            src = cam.undistort(np.stack([uu, vv], axis=-1))
        dark = None
        if not np.all(np.isfinite(src)):
            if not isinstance(cam, LensCamera) or cam.lens.model == "division":
                raise ValueError(f"λ = {cam.lam:g} px⁻² folds the image over itself; use a smaller |λ|")
            # outside the lens's image circle: sample the centre, then paint it dark
            dark = ~np.all(np.isfinite(src), axis=-1)
            if dark.all():
                raise ValueError("the lens images no pixel of the frame")
            src[dark] = cam.center_px
        u_src, v_src = src[..., 0].astype(np.float32), src[..., 1].astype(np.float32)
        x0, y0 = int(np.floor(u_src.min())) - 1, int(np.floor(v_src.min())) - 1
        x1, y1 = int(np.ceil(u_src.max())) + 2, int(np.ceil(v_src.max())) + 2
        return _Maps(_camera_key(cam), u_src, v_src, (x0, y0, x1 - x0, y1 - y0), dark)

    @property
    def canvas_px(self) -> tuple[int, int]:
        """(w, h) of the undistorted canvas a full frame renders."""
        assert self._maps is not None
        return self._maps.window_px[2], self._maps.window_px[3]

    # -- rendering ----------------------------------------------------------------
    def _window_for(
        self, x0: int, y0: int, w: int, h: int, fixed: bool = True
    ) -> tuple[tuple[int, int, int, int], np.ndarray, np.ndarray]:
        """Undistorted window covering a distorted region, and fixed-point remap maps into it."""
        m = self._maps
        assert m is not None
        full = (x0, y0, w, h) == (0, 0, *self._camera.image_size_px)
        if full and fixed and self._full_maps is not None:
            return m.window_px, *self._full_maps
        us, vs = m.u_src[y0 : y0 + h, x0 : x0 + w], m.v_src[y0 : y0 + h, x0 : x0 + w]
        if full:
            win = m.window_px
        else:
            wx0, wy0 = int(np.floor(us.min())) - 1, int(np.floor(vs.min())) - 1
            wx1, wy1 = int(np.ceil(us.max())) + 2, int(np.ceil(vs.max())) + 2
            win = (wx0, wy0, wx1 - wx0, wy1 - wy0)
        # The GL buffer is bottom row first: fold the flip into the map. Fixed-point maps
        # (1/32 px) are faster and identical for a frame and its ROIs.
        map_x = us - np.float32(win[0])
        map_y = np.float32(win[3] - 1 + win[1]) - vs
        if not fixed:  # nearest-neighbour labels need the exact (rounding) float maps
            return win, map_x, map_y
        m1, m2 = cv2.convertMaps(map_x, map_y, cv2.CV_16SC2)
        if full:
            self._full_maps = (m1, m2)
        return win, m1, m2

    def render(
        self,
        data: mujoco.MjData,
        roi_px: tuple[int, int, int, int] | None = None,
        labels: bool = False,
        noise: bool = True,
    ) -> tuple[np.ndarray, tuple[int, int, int, int]]:
        """Distorted BGR image (h, w, 3) uint8 of the frame or an ROI, and the clipped ROI.

        With ``labels`` the result is instead the (h, w) uint8 label image (no noise).
        """
        W, H = self._camera.image_size_px
        if roi_px is None:
            roi = (0, 0, W, H)
        else:
            x0, y0, w, h = (int(v) for v in roi_px)
            xa, ya = max(0, x0), max(0, y0)
            xb, yb = min(W, x0 + w), min(H, y0 + h)
            if xb <= xa or yb <= ya:
                raise ValueError(f"ROI {tuple(roi_px)} lies outside the {W}×{H} image")
            roi = (xa, ya, xb - xa, yb - ya)
        win, map_x, map_y = self._window_for(*roi, fixed=not labels)
        fx = self.effects
        if labels or fx.exposure_s <= 0:
            raw = self.r.render_window(data, self._camera, win, labels=labels)
        else:
            raw = self._exposed_window(data, win)
        dark = None
        if self._maps is not None and self._maps.dark is not None:
            x0, y0, w, h = roi
            dark = self._maps.dark[y0 : y0 + h, x0 : x0 + w]
        if labels:
            seg = cv2.remap(raw, map_x, map_y, cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE)
            lab = self.r.decode_labels(seg)
            if dark is not None:
                lab[dark] = 0
            return lab, roi
        img = cv2.remap(raw, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        img = cv2.cvtColor(img, cv2.COLOR_RGB2BGR)
        if dark is not None:
            img[dark] = 0
        if fx.has_gain:
            if self._gain is None:
                self._gain = gain_map(fx, self._camera.image_size_px, self._camera.center_px)
            x0, y0, w, h = roi
            img = apply_gain(img, self._gain[y0 : y0 + h, x0 : x0 + w])
        if noise and self.noise_sigma > 0:
            img = self._add_noise(img)
        if fx.jpeg_quality is not None:
            img = jpeg_round_trip(img, fx.jpeg_quality)
        return img, roi

    def _exposed_window(self, data: mujoco.MjData, win: tuple[int, int, int, int]) -> np.ndarray:
        """The window averaged over the exposure: sub-frames at the state integrated back in time."""
        model = self.r.model
        speed = float(np.max(np.abs(data.qvel), initial=0.0))
        # sub-frames enough that a part moving at the top speed steps ≤ ~1 mm between them; what
        # moves less than 0.1 mm in the exposure (a rod settled at a wall keeps ~1e-9 m/s) smears
        # by under a fifth of a pixel at the grid's finest scale (~2 px/mm): one render
        travel_m = speed * self.effects.exposure_s
        n = 1 if travel_m < 1e-4 else int(min(MAX_SUBFRAMES, 1 + np.ceil(travel_m / 1e-3)))
        if n <= 1:
            return self.r.render_window(data, self._camera, win)
        qpos0 = data.qpos.copy()
        acc: np.ndarray | None = None
        try:
            for k in range(n):
                back_s = -self.effects.exposure_s * k / (n - 1)
                data.qpos[:] = qpos0
                if k:
                    mujoco.mj_integratePos(model, data.qpos, data.qvel, back_s)
                mujoco.mj_kinematics(model, data)
                frame = self.r.render_window(data, self._camera, win).astype(np.float32)
                acc = frame if acc is None else acc + frame
        finally:
            data.qpos[:] = qpos0
            mujoco.mj_kinematics(model, data)
        assert acc is not None
        return np.clip(np.rint(acc / n), 0, 255).astype(np.uint8)

    def _add_noise(self, img: np.ndarray) -> np.ndarray:
        """Gaussian sensor noise; a seeded bank of noise, read at a random offset per frame."""
        W, H = self._camera.image_size_px
        pad = 97
        if self._noise is None:
            n = np.rint(self.rng.standard_normal((H + pad, W + pad, 3), dtype=np.float32) * self.noise_sigma)
            n = np.clip(n, -127, 127)
            self._noise = (np.maximum(n, 0).astype(np.uint8), np.maximum(-n, 0).astype(np.uint8))
        h, w = img.shape[:2]
        dy, dx = (int(v) for v in self.rng.integers(0, pad + 1 + np.array([H - h, W - w])))
        pos, neg = self._noise
        img = cv2.add(img, pos[dy : dy + h, dx : dx + w])
        return cv2.subtract(img, neg[dy : dy + h, dx : dx + w])


def canvas_window_px(cam: Camera) -> tuple[int, int, int, int]:
    """(x0, y0, w, h) of the undistorted window a full frame of ``cam`` renders (ValueError if none)."""
    return CameraRenderer._build_maps(cam).window_px


def label_centroids(labels: np.ndarray, n_labels: int, min_px: int = 4) -> np.ndarray:
    """Centroid (u, v) px of every label in a label image, (n_labels, 2); NaN if < ``min_px`` pixels."""
    h, w = labels.shape
    flat = labels.ravel().astype(np.int64)
    counts = np.bincount(flat, minlength=n_labels)[:n_labels]
    vv, uu = np.divmod(np.arange(h * w), w)
    su = np.bincount(flat, weights=uu, minlength=n_labels)[:n_labels]
    sv = np.bincount(flat, weights=vv, minlength=n_labels)[:n_labels]
    with np.errstate(invalid="ignore", divide="ignore"):
        c = np.column_stack([su / counts, sv / counts])
    c[counts < min_px] = np.nan
    return c
