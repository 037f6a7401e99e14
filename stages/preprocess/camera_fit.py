"""A physical camera per frame from the background homographies (paper §IV; the USD contract
stores a camera, DESIGN §4), with the camera model chosen over the whole shot.

The paper stops at homographies. The USD stage needs a pinhole camera per frame (transform and
focal length, principal point fixed at the image centre, square pixels) such that rendering the
background plane through it reproduces what the video shows; the acceptance is measured that way.

Geometry (all in the REFERENCE camera's frame = frame 0's camera: centre at the origin, identity
rotation, looking along -Z, +Y up; the background is the plane z = -d facing it):

    camera k:   cam_to_world = [R_k | C_k] (USD camera axes), focal f_k (px), K_k = [[f_k, 0, cx],
                [0, f_k, cy], [0, 0, 1]] with (cx, cy) = (W/2, H/2) in walkcap pixels (corner
                origin), F = diag(1, -1, -1) (USD camera axes → image axes: y down, z forward).
    plane:      points X = (X, Y, −d), plane coordinates u = (X, Y, 1); a point projects to
                pixel ~ K_k F R_k^T (X − C_k) = K_k F R_k^T [e1, e2, −d e3 − C_k] u =: G_k u.
    homography: frame k → frame 0 is H_k = G_0 G_k^{-1}, with G_0 = K_0 F diag(1, 1, −d).

With C_k = (a_k, b_k, 0) this gives the inverse (frame 0 → frame k) in closed form:

    H_k^{-1} = K_k F R_k^T T_k F K_0^{-1},    T_k = [[1, 0, a_k/d], [0, 1, b_k/d], [0, 0, 1]].

Models (tried simplest first, `CameraFitConfig.models`):
    'static'      R = I, C = 0, f = f0: H = I. Taken only if no frame's corners move more than
                  `static_tolerance_px` from frame 0's: a static shot gets one exact camera.
    'translation' R = I, C = (a, b, 0), f_k: H is a scale about the image centre plus a shift,
                  which is exactly a crop window moving over (and zooming into) a static video.
                  Linear least squares, in closed form.
    'rotation'    C = 0, R_k, f_k (pan, tilt, roll, zoom about a fixed centre: a tripod).
                  H_k = K_0 F R_k F K_k^{-1}, independent of d.
    'full'        R_k, C_k = (a, b, 0), f_k: a hand-held or dolly shot over a plane facing
                  camera 0 (closed-form start: the first two columns of K_k^{-1} H^{-1} K_0
                  are those of a rotation, which fixes f_k, R_k and then C_k).
A translation along the reference camera's axis scales a fronto-parallel plane exactly like a
zoom; for one plane the two are indistinguishable to first order, so C_z is fixed at 0 and such
motion is represented as zoom (where the paper omits, we choose and say which).

Fitting criterion (chosen): the corner transfer error in FRAME-k pixels, r = H_fit^{-1}(H_k(c))
− c over a 3×3 grid c of the frame (corners, edge midpoints, centre), i.e. how far the fitted
camera puts background points from where the measured registration puts them, in the image
where they are rendered. Frame-0 pixels are a poor yardstick for a wide pan: a frame turned by
60° maps its far corners 20-40× magnified into frame 0's image plane. Per-frame problems are
small (3, 4 or 6 unknowns) and solved together by a batched Levenberg-Marquardt in numpy,
started from closed forms (rotation: the polar factor of F K_0^{-1} H K_k F with f_k from the
column norms). The model chosen is the simplest whose per-frame corner residual has its 90th
percentile under `tolerance_px` and its maximum under `max_tolerance_px` (the fitted
homography is then also a model-consistent smoothing of the registration: on a virtual crop of
a real clip the translation camera is closer to the truth than the raw homographies).
Limitation: the background plane is assumed to face camera 0; a dominant plane seen obliquely
(a ground plane under a tracking shot) is not represented by 'full' and no model may pass.
Measured on a real one (DAVIS tennis; `pytest -s -m realdata tests/test_preprocess_mosaic.py -k
pan` prints it): the registration holds to 0.19 px, 'full' misses it by 2.3 px median
(rotation 4.4 px at the 90th percentile), and the plate rendered through the fitted camera is
28.4 dB outside the movers, against 34.6 dB through the registration. A plane whose normal all
frames share (H_0→k = K_k R_k (I − C_k nᵀ/d) K_0⁻¹, C_k in 3-D) was tried outside the repo
(2026-12-24 note): it explains the homographies, having nearly their freedom, but its plane is
not the court, and authoring it (a tilted, finely tessellated plane, since a tilted quad's
`st` is not projective) would give a DCC user a nonsensical background; not done.

Reference focal length f0: assumed from `horizontal_fov_deg` unless `estimate_focal` and the
shot rotates the camera: a rotating camera with zoom, known principal point and square pixels
determines its focal length (de Agapito, Hayman & Reid 2001); f0 is then the 1-D golden-section
minimiser of the rotation model's residual, kept only if it clearly beats the assumed value.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pipeline.camera_model import CameraTrack
from stages.preprocess.config import CameraFitConfig
from stages.preprocess.pixels import apply_homography, corner_error
from stages.preprocess.types import CameraMotion, Mosaic

MODELS = ("static", "translation", "rotation", "full")
_F = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class CameraFit:
    """The camera fitted to a shot's background homographies.

    Attributes:
        track: CameraTrack on the processing raster (cx, cy = W/2, H/2), in the reference
            camera's frame (metres; the background plane is z = -plane_depth_m).
        model: the model chosen ('static', 'translation', 'rotation' or 'full').
        residual_px: (T,) largest corner distance, frame-k pixels, between where the fitted
            camera and the measured homography put background points.
        residual_reference_px: (T,) the same in frame-0 pixels (pixels.corner_error of the
            fitted against the measured k → 0 homography).
        reference_focal_px: f0 used.
        focal_estimated: True if f0 came from the homographies, False if assumed.
        plane_depth_m: d.
        model_scores: {model: (p90, max) of its residual_px} for every model tried (run.json).
    """

    track: CameraTrack
    model: str
    residual_px: np.ndarray
    residual_reference_px: np.ndarray
    reference_focal_px: float
    focal_estimated: bool
    plane_depth_m: float
    model_scores: dict = field(default_factory=dict)

    def homographies(self) -> np.ndarray:
        """(T, 3, 3) frame-k → frame-0 homographies induced by the fitted cameras on the plane."""
        return plane_homographies(self.track, self.plane_depth_m)


# -- small vectorised geometry ----------------------------------------------------------------

def _intrinsics(f: np.ndarray, cx: float, cy: float) -> np.ndarray:
    f = np.asarray(f, dtype=np.float64)
    k = np.zeros(f.shape + (3, 3))
    k[..., 0, 0] = f
    k[..., 1, 1] = f
    k[..., 0, 2] = cx
    k[..., 1, 2] = cy
    k[..., 2, 2] = 1.0
    return k


def _inv_intrinsics(f: np.ndarray, cx: float, cy: float) -> np.ndarray:
    f = np.asarray(f, dtype=np.float64)
    k = np.zeros(f.shape + (3, 3))
    k[..., 0, 0] = 1.0 / f
    k[..., 1, 1] = 1.0 / f
    k[..., 0, 2] = -cx / f
    k[..., 1, 2] = -cy / f
    k[..., 2, 2] = 1.0
    return k


def _rodrigues(w: np.ndarray) -> np.ndarray:
    """(..., 3) rotation vectors → (..., 3, 3) rotation matrices."""
    w = np.asarray(w, dtype=np.float64)
    theta = np.linalg.norm(w, axis=-1)[..., None, None]
    kx = np.zeros(w.shape[:-1] + (3, 3))
    kx[..., 0, 1], kx[..., 0, 2] = -w[..., 2], w[..., 1]
    kx[..., 1, 0], kx[..., 1, 2] = w[..., 2], -w[..., 0]
    kx[..., 2, 0], kx[..., 2, 1] = -w[..., 1], w[..., 0]
    small = theta < 1e-8
    t = np.where(small, 1.0, theta)
    a = np.where(small, 1.0, np.sin(t) / t)
    b = np.where(small, 0.5, (1 - np.cos(t)) / (t * t))
    return np.eye(3) + a * kx + b * (kx @ kx)


def _polar_rotation(m: np.ndarray) -> np.ndarray:
    """(..., 3, 3) nearest rotations (det +1) to matrices defined up to a positive scale."""
    u, _, vt = np.linalg.svd(m)
    d = np.sign(np.linalg.det(u @ vt))
    u = u.copy()
    u[..., :, 2] *= d[..., None]
    return u @ vt


def _apply_batch(h: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """(T, 3, 3) homographies applied to (T, N, 2) or (N, 2) points → (T, N, 2)."""
    if pts.ndim == 2:
        pts = np.broadcast_to(pts, (h.shape[0],) + pts.shape)
    # A batched matmul, not einsum: einsum's loop is several times slower on these small
    # matrices, and the camera fit's Levenberg-Marquardt applies them thousands of times.
    ph = pts @ np.swapaxes(h[..., :, :2], 1, 2) + h[:, None, :, 2]
    return ph[..., :2] / ph[..., 2:3]


def _grid(width: int, height: int) -> np.ndarray:
    xs = np.array([0.0, width / 2.0, float(width)])
    ys = np.array([0.0, height / 2.0, float(height)])
    return np.array([[x, y] for y in ys for x in xs])


_CORNERS_IN_GRID = np.array([0, 2, 8, 6])


# -- batched Levenberg-Marquardt --------------------------------------------------------------

def _batch_lm(fun, p0: np.ndarray, iterations: int = 30, eps: float = 1e-6) -> np.ndarray:
    """Minimise ‖fun(p)[t]‖² independently for every row t of p (T, P); fun → (T, M)."""
    p = p0.copy()
    t_count, n_par = p.shape
    r = fun(p)
    cost = np.einsum("tm,tm->t", r, r)
    lam = np.full(t_count, 1e-3)
    for _ in range(iterations):
        jac = np.empty(r.shape + (n_par,))
        for j in range(n_par):
            dp = p.copy()
            dp[:, j] += eps
            jac[:, :, j] = (fun(dp) - r) / eps
        jac_t = np.swapaxes(jac, 1, 2)
        jtj = jac_t @ jac  # batched matmuls: several times faster than einsum here
        g = (jac_t @ r[..., None])[..., 0]
        diag = np.einsum("tii->ti", jtj)
        a = jtj + (lam[:, None] * (diag + 1e-12))[..., None] * np.eye(n_par)
        step = -np.linalg.solve(a, g[..., None])[..., 0]
        pn = p + step
        rn = fun(pn)
        cn = np.einsum("tm,tm->t", rn, rn)
        better = np.isfinite(cn) & (cn < cost)
        p[better], r[better], cost[better] = pn[better], rn[better], cn[better]
        lam = np.where(better, np.maximum(lam * 0.3, 1e-9), np.minimum(lam * 10.0, 1e9))
        if np.all(np.abs(step[better]) < 1e-10) and better.any() or np.all(lam > 1e8):
            break
    return p


# -- the models -------------------------------------------------------------------------------

@dataclass(frozen=True)
class _Problem:
    h: np.ndarray
    """(T, 3, 3) measured frame k → frame 0."""
    width: int
    height: int
    f0: float
    grid: np.ndarray
    """(N, 2) frame-k sample points."""
    target0: np.ndarray
    """(T, N, 2) where the measured homographies put them in frame 0."""

    @property
    def cx(self) -> float:
        return self.width / 2.0

    @property
    def cy(self) -> float:
        return self.height / 2.0


def _problem(h: np.ndarray, width: int, height: int, f0: float) -> _Problem:
    grid = _grid(width, height)
    return _Problem(h, width, height, f0, grid, _apply_batch(h, grid))


def _inverse_homographies(pr: _Problem, rot: np.ndarray, tau: np.ndarray, f: np.ndarray) -> np.ndarray:
    """(T, 3, 3) frame 0 → frame k: K_k F R^T T F K_0^{-1}; tau = (a, b)·f0/d in pixels."""
    t = np.tile(np.eye(3), (len(f), 1, 1))
    t[:, 0, 2] = tau[:, 0] / pr.f0
    t[:, 1, 2] = tau[:, 1] / pr.f0
    k0i = _inv_intrinsics(np.array(pr.f0), pr.cx, pr.cy)
    return _intrinsics(f, pr.cx, pr.cy) @ _F @ np.swapaxes(rot, 1, 2) @ t @ _F @ k0i


def _residuals(pr: _Problem, inv_h: np.ndarray) -> np.ndarray:
    """(T, N, 2) frame-k transfer errors."""
    return _apply_batch(inv_h, pr.target0) - pr.grid


def _fit_translation(pr: _Problem) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Closed form: x_k − c = σ (x_0 − c) + (u, v) per frame, least squares in frame-k px."""
    x0 = pr.target0 - np.array([pr.cx, pr.cy])
    xk = pr.grid - np.array([pr.cx, pr.cy])
    n = pr.grid.shape[0]
    # Normal equations of [x0x 1 0; x0y 0 1] [σ u v]^T = [xkx; xky].
    s_xx = np.sum(x0 ** 2, axis=(1, 2))
    s_x = x0[..., 0].sum(1)
    s_y = x0[..., 1].sum(1)
    a = np.zeros((len(x0), 3, 3))
    a[:, 0, 0], a[:, 0, 1], a[:, 0, 2] = s_xx, s_x, s_y
    a[:, 1, 0], a[:, 1, 1] = s_x, n
    a[:, 2, 0], a[:, 2, 2] = s_y, n
    b = np.stack([np.sum(x0 * xk, axis=(1, 2)), xk[:, 0].sum() * np.ones(len(x0)), xk[:, 1].sum() * np.ones(len(x0))], 1)
    sol = np.linalg.solve(a, b[..., None])[..., 0]
    sigma = np.clip(sol[:, 0], 1e-6, None)
    f = pr.f0 * sigma
    # x_k − cx = f_k ((x0 − cx)/f0 − a/d)  →  u = −f_k a/d,  v = +f_k b/d  (see module doc).
    tau = np.stack([-sol[:, 1] / sigma, sol[:, 2] / sigma], axis=1)
    rot = np.tile(np.eye(3), (len(f), 1, 1))
    return rot, tau, f


def _rotation_init(pr: _Problem) -> tuple[np.ndarray, np.ndarray]:
    """Closed form: F K_0^{-1} H T_c diag(f, f, 1) F ∝ R, f from equal column norms."""
    k0i = _inv_intrinsics(np.array(pr.f0), pr.cx, pr.cy)
    tc = np.array([[1.0, 0, pr.cx], [0, 1.0, pr.cy], [0, 0, 1.0]])
    m = _F @ k0i @ pr.h @ tc
    n1 = np.linalg.norm(m[:, :, 0], axis=1)
    n2 = np.linalg.norm(m[:, :, 1], axis=1)
    n3 = np.linalg.norm(m[:, :, 2], axis=1)
    f = n3 / np.sqrt(0.5 * (n1 ** 2 + n2 ** 2))
    f = np.where(np.isfinite(f) & (f > 0), f, pr.f0)
    rot = _polar_rotation(m @ _intrinsic_scale(f) @ _F)
    return rot, f


def _intrinsic_scale(f: np.ndarray) -> np.ndarray:
    d = np.zeros((len(f), 3, 3))
    d[:, 0, 0] = f
    d[:, 1, 1] = f
    d[:, 2, 2] = 1.0
    return d


def _fit_rotation(pr: _Problem, iterations: int = 30) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rot0, f_init = _rotation_init(pr)
    zeros = np.zeros((len(f_init), 2))

    def fun(p):
        rot = rot0 @ _rodrigues(p[:, :3])
        return _residuals(pr, _inverse_homographies(pr, rot, zeros, f_init * np.exp(p[:, 3]))).reshape(len(p), -1)

    p = _batch_lm(fun, np.zeros((len(f_init), 4)), iterations)
    return rot0 @ _rodrigues(p[:, :3]), zeros, f_init * np.exp(p[:, 3])


def _full_init(pr: _Problem, f_fallback: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Closed-form decomposition of H^{-1} = K_k F R^T T F K_0^{-1} (module doc).

    With A = T_c^{-1} H^{-1} K_0 and D = diag(1/f_k, 1/f_k, 1): D A = λ Q (I + u e3^T), Q =
    F R^T F, u = (−a/d, b/d, 0). The first two columns of D A are orthogonal and of equal
    length (two equations, least squares, in g = 1/f_k²); Q follows from them, u from the
    third column. Where the columns do not fix f_k (no rotation: the third-row entries vanish)
    `f_fallback` is used.
    """
    tci = np.array([[1.0, 0, -pr.cx], [0, 1.0, -pr.cy], [0, 0, 1.0]])
    a = tci @ np.linalg.inv(pr.h) @ _intrinsics(np.array(pr.f0), pr.cx, pr.cy)
    a1, a2 = a[:, :, 0], a[:, :, 1]
    p1 = a1[:, 0] * a2[:, 0] + a1[:, 1] * a2[:, 1]
    q1 = -a1[:, 2] * a2[:, 2]
    p2 = a1[:, 0] ** 2 + a1[:, 1] ** 2 - a2[:, 0] ** 2 - a2[:, 1] ** 2
    q2 = a2[:, 2] ** 2 - a1[:, 2] ** 2
    den = p1 * p1 + p2 * p2
    g = (p1 * q1 + p2 * q2) / np.where(den > 0, den, 1.0)
    scale = np.sqrt(0.5 * (a1[:, 0] ** 2 + a1[:, 1] ** 2 + a2[:, 0] ** 2 + a2[:, 1] ** 2))
    # g is trustworthy only when the perspective entries are not lost in rounding.
    informative = (np.abs(a1[:, 2]) + np.abs(a2[:, 2])) * pr.f0 > 1e-6 * scale
    f = np.where(informative & (g > 0), 1.0 / np.sqrt(np.where(g > 0, g, 1.0)), f_fallback)
    f = np.where(np.isfinite(f) & (f > 0.05 * pr.f0) & (f < 20 * pr.f0), f, f_fallback)
    d = _inv_intrinsics(f, 0.0, 0.0)  # diag(1/f, 1/f, 1)
    da = d @ a
    lam = np.sqrt(0.5 * (np.sum(da[:, :, 0] ** 2, axis=1) + np.sum(da[:, :, 1] ** 2, axis=1)))
    c1 = da[:, :, 0] / lam[:, None]
    c2 = da[:, :, 1] / lam[:, None]
    q = np.stack([c1, c2, np.cross(c1, c2)], axis=2)
    q = _polar_rotation(q)
    # λ's sign: the decomposition holds for ±λ; the right one gives Q e3 + Q u with u_z = 0.
    u = np.einsum("tji,tj->ti", q, da[:, :, 2] / lam[:, None]) - np.array([0.0, 0.0, 1.0])
    flip = np.abs(u[:, 2]) > np.abs(u[:, 2] + 2.0)
    u = np.where(flip[:, None], -u - 2 * np.array([0.0, 0.0, 1.0]), u)
    rot = _F @ np.swapaxes(q, 1, 2) @ _F
    tau = np.stack([-u[:, 0] * pr.f0, u[:, 1] * pr.f0], axis=1)
    return rot, tau, f


def _fit_full(pr: _Problem, start: tuple[np.ndarray, np.ndarray, np.ndarray], iterations: int = 40):
    rot0, tau0, f_init = start

    def fun(p):
        rot = rot0 @ _rodrigues(p[:, :3])
        return _residuals(pr, _inverse_homographies(pr, rot, tau0 + p[:, 3:5], f_init * np.exp(p[:, 5]))).reshape(len(p), -1)

    p = _batch_lm(fun, np.zeros((len(f_init), 6)), iterations)
    return rot0 @ _rodrigues(p[:, :3]), tau0 + p[:, 3:5], f_init * np.exp(p[:, 5])


def _corner_residual(pr: _Problem, inv_h: np.ndarray) -> np.ndarray:
    r = _residuals(pr, inv_h)[:, _CORNERS_IN_GRID]
    return np.max(np.linalg.norm(r, axis=-1), axis=1)


def _score(res: np.ndarray) -> tuple[float, float]:
    finite = res[np.isfinite(res)]
    if finite.size == 0:
        return float("inf"), float("inf")
    return float(np.percentile(finite, 90)), float(finite.max())


def _estimate_focal(h: np.ndarray, width: int, height: int, cfg: CameraFitConfig, f_assumed: float) -> tuple[float, bool]:
    """Golden-section search of f0 minimising the rotation model's residual (subsampled shot)."""
    step = max(1, len(h) // 80)
    hs = h[::step]
    if len(hs) < 3:
        return f_assumed, False

    def cost(log_f: float) -> float:
        pr = _problem(hs, width, height, float(np.exp(log_f)))
        rot, tau, f = _fit_rotation(pr, iterations=12)
        res = _corner_residual(pr, _inverse_homographies(pr, rot, tau, f))
        return float(np.sqrt(np.mean(np.minimum(res, 20.0) ** 2)))

    lo = np.log(width / 2.0 / np.tan(np.radians(cfg.focal_search_fov_deg[1]) / 2.0))
    hi = np.log(width / 2.0 / np.tan(np.radians(cfg.focal_search_fov_deg[0]) / 2.0))
    g = (np.sqrt(5.0) - 1.0) / 2.0
    a, b = lo, hi
    c, d = b - g * (b - a), a + g * (b - a)
    fc, fd = cost(c), cost(d)
    for _ in range(28):
        if fc < fd:
            b, d, fd = d, c, fc
            c = b - g * (b - a)
            fc = cost(c)
        else:
            a, c, fc = c, d, fd
            d = a + g * (b - a)
            fd = cost(d)
    best = (a + b) / 2.0
    c_best, c_assumed = cost(best), cost(np.log(f_assumed))
    # Evidence, not a coin toss: the estimate must clearly explain the homographies better.
    if c_best < 0.8 * c_assumed and c_assumed - c_best > 0.02:
        return float(np.exp(best)), True
    return f_assumed, False


def fit_camera(
    motion: CameraMotion,
    width: int,
    height: int,
    plane_depth_m: float,
    config: CameraFitConfig = CameraFitConfig(),
) -> CameraFit:
    """Fit a pinhole camera per frame to `motion` (frame k → frame 0 homographies).

    Args:
        motion: CameraMotion on the processing raster (walkcap pixels).
        width, height: processing raster, pixels.
        plane_depth_m: distance d of the background plane in front of the reference camera
            (metres; sets the scale of camera translations, not of rotations or zoom).
        config: CameraFitConfig.

    Returns:
        CameraFit (track in the reference camera's frame, model, per-frame residuals).
    """
    cfg = config
    h = np.asarray(motion.to_reference, dtype=np.float64)
    if h.ndim != 3 or h.shape[1:] != (3, 3) or len(h) == 0:
        raise ValueError(f"motion.to_reference must be (T, 3, 3), got {h.shape}")
    if not plane_depth_m > 0:
        raise ValueError(f"plane depth must be positive, got {plane_depth_m}")
    unknown = [m for m in cfg.models if m not in MODELS]
    if unknown:
        raise ValueError(f"camera models {unknown}; valid: {', '.join(MODELS)}")
    h = h / h[:, 2:3, 2:3]
    t_count = len(h)
    f_assumed = width / 2.0 / np.tan(np.radians(cfg.horizontal_fov_deg) / 2.0)
    corners = np.array([[0.0, 0.0], [width, 0.0], [width, height], [0.0, height]])
    static_motion = np.max(np.linalg.norm(_apply_batch(h, corners) - corners, axis=-1), axis=1)

    candidates: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
    scores: dict[str, tuple[float, float]] = {}
    residuals: dict[str, np.ndarray] = {}
    f0 = f_assumed
    estimated = False
    if cfg.estimate_focal and any(m in cfg.models for m in ("rotation", "full")) and np.max(static_motion) > cfg.static_tolerance_px:
        f0, estimated = _estimate_focal(h, width, height, cfg, f_assumed)
    pr = _problem(h, width, height, f0)
    eye = np.tile(np.eye(3), (t_count, 1, 1))
    zeros = np.zeros((t_count, 2))
    for name in MODELS:
        if name not in cfg.models:
            continue
        if name == "static":
            params = (eye, zeros, np.full(t_count, f0))
            res = static_motion
        else:
            if name == "translation":
                params = _fit_translation(pr)
            elif name == "rotation":
                params = _fit_rotation(pr)
            else:
                inits = [candidates.get("rotation") or _fit_rotation(pr),
                         candidates.get("translation") or _fit_translation(pr)]
                inits.append(_full_init(pr, inits[1][2]))
                # Start each frame from whichever initial guess explains it best.
                res0 = np.stack([_corner_residual(pr, _inverse_homographies(pr, *p)) for p in inits])
                best = np.argmin(np.where(np.isfinite(res0), res0, np.inf), axis=0)
                start = tuple(np.stack([p[i] for p in inits])[best, np.arange(t_count)] for i in range(3))
                params = _fit_full(pr, start)
            res = _corner_residual(pr, _inverse_homographies(pr, *params))
        candidates[name] = params
        residuals[name] = res
        scores[name] = _score(res)

    chosen = None
    for name in cfg.models:
        p90, worst = scores[name]
        tol = cfg.tolerance_px
        lim = cfg.static_tolerance_px if name == "static" else cfg.max_tolerance_px
        if p90 <= tol and worst <= lim:
            chosen = name
            break
    if chosen is None:
        chosen = min((n for n in cfg.models if n != "static"), key=lambda n: scores[n], default="static")
    rot, tau, f = candidates[chosen]
    centres = np.zeros((t_count, 3))
    centres[:, 0] = tau[:, 0] / f0 * plane_depth_m
    centres[:, 1] = tau[:, 1] / f0 * plane_depth_m
    mats = np.tile(np.eye(4), (t_count, 1, 1))
    mats[:, :3, :3] = rot
    mats[:, :3, 3] = centres
    # Frame 0 is the reference by definition; pin it exactly (its homography is I).
    mats[0] = np.eye(4)
    f = np.asarray(f, dtype=np.float64).copy()
    f[0] = f0
    far = max(1000.0, 20.0 * plane_depth_m)
    track = CameraTrack(width, height, mats, f, width / 2.0, height / 2.0, clipping=(0.05, far))
    fitted = plane_homographies(track, plane_depth_m)
    res_ref = np.array([corner_error(fitted[k], h[k], width, height) for k in range(t_count)])
    return CameraFit(track, chosen, residuals[chosen], res_ref, float(f0), estimated, float(plane_depth_m),
                     {n: scores[n] for n in scores})


def _plane_to_pixels(track: CameraTrack, depth: float) -> np.ndarray:
    """(T, 3, 3) G_k: plane coordinates (X, Y, 1) of z = -depth → frame-k pixels."""
    m = np.asarray(track.cam_to_world, dtype=np.float64)
    rot_t = np.swapaxes(m[:, :3, :3], 1, 2)
    c = m[:, :3, 3]
    p = np.zeros((len(m), 3, 3))
    p[:, 0, 0] = 1.0
    p[:, 1, 1] = 1.0
    p[:, :, 2] = -c
    p[:, 2, 2] += -depth
    return _intrinsics(np.asarray(track.focal_px), track.cx, track.cy) @ _F @ rot_t @ p


def plane_homographies(track: CameraTrack, depth: float) -> np.ndarray:
    """(T, 3, 3) frame-k → frame-0 pixel homographies induced by the plane z = -depth, seen
    through `track` (G_0 G_k^{-1}, see the module docstring); normalised to H[2, 2] = 1."""
    g = _plane_to_pixels(track, depth)
    h = g[0] @ np.linalg.inv(g)
    return h / h[:, 2:3, 2:3]


def background_plane_corners(track: CameraTrack, mosaic: Mosaic, depth: float) -> np.ndarray:
    """(4, 3) metres: where the mosaic image's corners lie on the plane z = -depth.

    Corners in the order pipeline.usd.background expects: bottom-left, bottom-right,
    top-right, top-left of the image (mosaic pixels (0, Hm), (Wm, Hm), (Wm, 0), (0, 0), walkcap
    corner-origin convention). Each is taken to frame 0's pixels by the mosaic's
    reference_to_mosaic inverse and cast through camera 0 onto the plane, so that rendering the
    textured plane through camera k reproduces the mosaic → frame-k mapping.
    """
    hm, wm = mosaic.image.shape[:2]
    corners_m = np.array([[0.0, hm], [wm, hm], [wm, 0.0], [0.0, 0.0]])
    px0 = apply_homography(np.linalg.inv(mosaic.reference_to_mosaic), corners_m)
    m0 = np.asarray(track.cam_to_world[0], dtype=np.float64)
    f0 = float(track.focal_px[0])
    rays = np.stack([(px0[:, 0] - track.cx) / f0, -(px0[:, 1] - track.cy) / f0, -np.ones(4)], axis=1) @ m0[:3, :3].T
    origin = m0[:3, 3]
    s = (-depth - origin[2]) / rays[:, 2]
    if np.any(~np.isfinite(s)) or np.any(s <= 0):
        raise ValueError("a mosaic corner's ray does not reach the background plane (mosaic beyond 90° of frame 0)")
    return origin + s[:, None] * rays
