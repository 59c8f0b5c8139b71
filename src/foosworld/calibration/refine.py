"""Joint least-squares refinement of f, λ, pose, ratios and d_l (METHOD §8, **Beyond**).

Residuals: distorted-pixel reprojection errors (eq. 3–5) of the controlled foosmen over many
frames at arbitrary α's (not only L and R), optionally plus features off the rod plane with
known table coordinates (e.g. the centre spot at ``(0.5 d_l, 0.5 d_w, d_h)``).

Parameters (names as in :attr:`RefineResult.names`): ``f_px``, ``lam_e9`` (λ in 10⁻⁹ px⁻²),
``rvec0..2``, ``tvec0..2`` (table→camera, d_w), the strokes ``s_k, s_d, s_m, s_a`` (spacings
follow from eq. 12 and the centred keeper stroke, which also fixes the scale: without them a
global scale of the table would be a gauge freedom), ``d_l`` and ``blob_z_over_dr``.

``blob_z_over_dr``: the centroid of a foosman's blob is not on the rod axis but at an
effective depth ``Z = blob_z_over_dr · d_r`` below it (the body hangs 0.5 d_r towards the
field, METHOD §2 invariant 7, §8). All foosmen share it, so from foosmen alone it is a gauge
of the camera translation (PnP finds the plane of the centroids): only off-plane features
make it observable. Likewise f: every foosman lies in one plane, so extra α's shrink the
noise but cannot lift the one-edge-tilt degeneracy; the returned standard deviations (from
the Jacobian) show which parameters the data actually determine.

Caveat: the standard deviations describe pixel noise only, not a wrong model. A single
off-plane feature (2 residuals) is fitted exactly, so nothing checks it: with the blob height
wrongly fixed, one centre spot can make f look well determined and wrong. Use several
off-plane features, or fit the blob height, before trusting f from them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from foosworld.camera import Camera
from foosworld.errors import CalibrationError
from foosworld.topology import DEFAULT_LAYOUT, ROLE_KEYS, Layout, TopologyRatios

PARAM_NAMES: tuple[str, ...] = (
    "f_px",
    "lam_e9",
    "rvec0",
    "rvec1",
    "rvec2",
    "tvec0",
    "tvec1",
    "tvec2",
    "s_k",
    "s_d",
    "s_m",
    "s_a",
    "d_l",
    "blob_z_over_dr",
)


@dataclass(frozen=True)
class MenObservations:
    """Controlled foosmen seen in M frames.

    ``alphas`` (M, R): α of each controlled rod in ``layout.controlled`` order (keeper,
    defence, midfield, attack). ``uv_px`` (M, 11, 2): *distorted* pixels, NaN where a foosman
    was not detected.
    """

    alphas: np.ndarray
    uv_px: np.ndarray


@dataclass(frozen=True)
class KnownPoints:
    """Features with known table coordinates, e.g. on the field plane.

    Coordinates are relative so they scale with the estimate: ``X = x_over_dl · d_l``,
    ``Y = y_dw``, ``Z = z_over_dh · d_h`` (``d_h = 0.5 d_r``, eq. 17). Shapes (P,) each;
    ``uv_px`` (P, 2) distorted pixels. The centre spot is (0.5, 0.5, 1).
    """

    x_over_dl: np.ndarray
    y_dw: np.ndarray
    z_over_dh: np.ndarray
    uv_px: np.ndarray


@dataclass(frozen=True)
class RefineSettings:
    """What to estimate and how.

    ``fix_focal`` / ``fix_lam``: keep the initial (known) value. ``fit_blob_height``: estimate
    ``blob_z_over_dr`` (else keep ``blob_z_over_dr``). ``noise_px``: pixel noise for the
    covariance; ``None`` uses the residual RMS. ``loss``: scipy loss (``"soft_l1"`` tolerates
    a few misdetections; scaled by ``noise_px`` or 1 px). ``rel_std_max``: f is reported
    observable when its relative std is at most this.
    """

    fix_focal: bool = False
    fix_lam: bool = False
    fit_blob_height: bool = False
    blob_z_over_dr: float = 0.0
    noise_px: float | None = None
    loss: str = "linear"
    rel_std_max: float = 0.03


@dataclass(frozen=True)
class RefineResult:
    """Refined model and its uncertainty.

    ``std``: 1-σ of every parameter (``inf`` where the data do not determine it; fixed
    parameters are 0). ``cov`` (P, P) over ``names``. ``rms_px``: reprojection RMS.
    """

    camera: Camera
    ratios: TopologyRatios
    blob_z_over_dr: float
    std: dict[str, float]
    names: tuple[str, ...]
    cov: np.ndarray
    rms_px: float
    n_residuals: int
    focal_observable: bool
    reason: str
    success: bool
    notes: tuple[str, ...] = field(default_factory=tuple)


@dataclass(frozen=True)
class _ManTable:
    rod_col: np.ndarray  # (11,) column of its rod in alphas
    rod_index: np.ndarray  # (11,) rod index along X
    stroke_col: np.ndarray  # (11,) 0..3: which stroke (k, d, m, a order of KEYS)
    j: np.ndarray  # (11,) index on the rod
    n_men: np.ndarray  # (11,)


_STROKE_KEYS = ("s_k", "s_d", "s_m", "s_a")


def _man_table(layout: Layout) -> _ManTable:
    cols, idx, sc, js, ns = [], [], [], [], []
    for c, rod in enumerate(layout.controlled):
        key = f"s_{ROLE_KEYS[rod.role]}"
        for j in range(rod.n_men):
            cols.append(c)
            idx.append(rod.index)
            sc.append(_STROKE_KEYS.index(key))
            js.append(j)
            ns.append(rod.n_men)
    return _ManTable(*(np.array(a) for a in (cols, idx, sc, js, ns)))


def _world(p: np.ndarray, alphas: np.ndarray, men: _ManTable, n_rods: int) -> np.ndarray:
    """Table XYZ (M, 11, 3) of the foosmen for parameters p."""
    s = p[8:12][men.stroke_col]
    d_l, bz = p[12], p[13]
    d_r = d_l / (n_rods - 1)
    # eq. 12 and the centred keeper stroke give each spacing from its stroke
    spacing = np.where(men.n_men == 1, (1 - s) / 2, (1 - s) / np.maximum(men.n_men - 1, 1))
    offset = np.where(men.n_men == 1, spacing, men.j * spacing)
    y = alphas[:, men.rod_col] * s + offset
    x = np.broadcast_to(men.rod_index * d_r, y.shape)
    z = np.full(y.shape, bz * d_r)
    return np.stack([x, y, z], axis=-1)


def _camera(p: np.ndarray, base: Camera) -> Camera:
    return Camera(
        float(p[0]), base.principal_point_px, float(p[1]) * 1e-9, p[2:5], p[5:8], base.image_size_px
    )


def refine(
    camera: Camera,
    ratios: TopologyRatios,
    observations: MenObservations,
    *,
    known_points: KnownPoints | None = None,
    settings: RefineSettings = RefineSettings(),
    layout: Layout = DEFAULT_LAYOUT,
) -> RefineResult:
    """Jointly refine the model from an initial ``camera`` and ``ratios`` (METHOD §8).

    Raises :class:`CalibrationError` if there are fewer residuals than free parameters.
    """
    men = _man_table(layout)
    alphas = np.asarray(observations.alphas, dtype=float)
    uv = np.asarray(observations.uv_px, dtype=float)
    if alphas.ndim != 2 or alphas.shape[1] != len(layout.controlled):
        raise ValueError(f"alphas must have shape (M, {len(layout.controlled)}), got {alphas.shape}")
    if uv.shape != (len(alphas), len(men.j), 2):
        raise ValueError(f"uv_px must have shape ({len(alphas)}, {len(men.j)}, 2), got {uv.shape}")
    seen = np.all(np.isfinite(uv), axis=-1)

    p0 = np.concatenate(
        [
            [camera.focal_px, camera.lam * 1e9],
            camera.rvec,
            camera.tvec,
            [ratios.s_k, ratios.s_d, ratios.s_m, ratios.s_a, ratios.d_l, settings.blob_z_over_dr],
        ]
    )
    free = np.ones(len(p0), bool)
    free[0] = not settings.fix_focal
    free[1] = not settings.fix_lam
    free[13] = settings.fit_blob_height
    n_rods = layout.n_rods

    kp = known_points
    if kp is not None:
        kp_uv = np.asarray(kp.uv_px, float).reshape(-1, 2)

    def full(q: np.ndarray) -> np.ndarray:
        p = p0.copy()
        p[free] = q
        return p

    def residuals(q: np.ndarray) -> np.ndarray:
        p = full(q)
        cam = _camera(p, camera)
        xyz = _world(p, alphas, men, n_rods)[seen]
        r = [(cam.project(xyz) - uv[seen]).ravel()]
        if kp is not None:
            d_l = p[12]
            d_h = 0.5 * d_l / (n_rods - 1)
            pts = np.column_stack([kp.x_over_dl * d_l, kp.y_dw, kp.z_over_dh * d_h])
            r.append((cam.project(pts) - kp_uv).ravel())
        out = np.concatenate(r)
        return np.where(np.isfinite(out), out, 1e6)  # NaN: a point the lens model cannot map

    n_res = int(2 * seen.sum() + (0 if kp is None else 2 * len(kp_uv)))
    if n_res <= free.sum():
        raise CalibrationError(
            f"refinement has {n_res} residuals for {free.sum()} free parameters; observe more frames"
        )
    f_scale = settings.noise_px or 1.0
    # Physical bounds keep a degenerate problem from wandering to f < 0 or d_l < 0.
    lo = np.full(len(p0), -np.inf)
    hi = np.full(len(p0), np.inf)
    lo[0], lo[8:12], hi[8:12], lo[12] = 1.0, 1e-3, 1.0 - 1e-3, 1e-3
    lo[13], hi[13] = -1.0, 1.0
    x0 = np.clip(p0[free], lo[free] + 1e-9, hi[free] - 1e-9)
    sol = least_squares(
        residuals,
        x0,
        method="trf",
        x_scale="jac",
        loss=settings.loss,
        f_scale=f_scale,
        bounds=(lo[free], hi[free]),
        xtol=1e-12,
        ftol=1e-12,
        gtol=1e-12,
        max_nfev=50 * (1 + int(free.sum())),
    )
    p = full(sol.x)
    res = residuals(sol.x)
    rms = float(np.sqrt(np.mean(res**2)))
    dof = max(n_res - int(free.sum()), 1)
    sigma2 = settings.noise_px**2 if settings.noise_px else float(np.sum(res**2) / dof)

    # Covariance σ² (JᵀJ)⁻¹ with column scaling; near-null directions get (near-)infinite
    # variance instead of the misleadingly small numbers a pseudo-inverse would give.
    J = sol.jac
    c = np.linalg.norm(J, axis=0)
    c[c == 0] = 1.0
    Jn = J / c
    e, V = np.linalg.eigh(Jn.T @ Jn)
    e = np.maximum(e, e.max() * 1e-15 if e.max() > 0 else 1e-300)
    cov_free = (V / e) @ V.T * sigma2 / np.outer(c, c)
    cov = np.zeros((len(p0), len(p0)))
    cov[np.ix_(free, free)] = cov_free
    std = {n: float(math.sqrt(max(cov[i, i], 0.0))) for i, n in enumerate(PARAM_NAMES)}
    std["lam"] = std.pop("lam_e9") * 1e-9

    cam = _camera(p, camera)
    s = dict(zip(_STROKE_KEYS, p[8:12], strict=True))
    strokes = {rod.role: float(s[f"s_{ROLE_KEYS[rod.role]}"]) for rod in layout.controlled}
    rat = TopologyRatios.from_strokes(strokes, float(p[12]), layout)

    if settings.fix_focal:
        observable, reason = True, "focal length fixed (known)"
    else:
        rel = std["f_px"] / p[0]
        observable = bool(p[0] > 1.0 and rel <= settings.rel_std_max)
        reason = (
            ""
            if observable
            else (
                f"f = {p[0]:.0f} ± {std['f_px']:.0f} px ({100 * rel:.1f} %): the data do not determine f "
                "(one plane, little perspective); fix f or add off-plane features"
            )
        )
    notes = []
    if kp is not None and len(kp_uv) < 2:
        notes.append(
            "one off-plane feature is fitted exactly, so its consistency is unchecked; "
            "f and the blob height from it rest on the model being right"
        )
    if settings.fit_blob_height and not std["blob_z_over_dr"] < 0.05:
        notes.append("blob height is not determined by these data (needs off-plane features)")
    return RefineResult(
        camera=cam,
        ratios=rat,
        blob_z_over_dr=float(p[13]),
        std=std,
        names=PARAM_NAMES,
        cov=cov,
        rms_px=rms,
        n_residuals=n_res,
        focal_observable=observable,
        reason=reason,
        success=bool(sol.success),
        notes=tuple(notes),
    )
