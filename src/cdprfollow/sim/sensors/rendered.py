"""A rendered camera: AprilTag images, a real detector, the calibration chain.

Where :class:`~cdprfollow.sim.sensors.camera.StatisticalCamera` draws pose errors from a model,
this camera produces them the way the paper's pipeline does:

1. **Render** a grayscale frame (the spec's resolution, 640 × 480 by default) from the *true*
   camera (pose, intrinsics, lens distortion) of every tag in view. A planar tag is an exact
   homography of its bitmap (the bitmaps of ``RenderSpec.family``, 36h11 by default, come from
   OpenCV's AprilTag dictionary), warped with the projections of its four outer corners (distortion is applied to the corners, so it is exact at the corners and
   first-order inside a tag of ≈ 30 px). The platform's body, an opaque box, is drawn in the
   same far-to-near order, so it hides the world tags behind it (they are then not detected)
   and carries the platform tag on its face. Then the lens blur (Gaussian, 0.7 px by
   default), sensor noise (Gaussian, gray levels) and an exposure gain.
2. **Detect** with OpenCV's ArUco detector on that family's dictionary with sub-pixel corner
   refinement.
3. **Estimate each tag's pose** from its four corners with ``solvePnPGeneric`` and
   ``SOLVEPNP_IPPE_SQUARE``, using the *estimated* intrinsics and distortion (a calibration
   error drawn per run) and the *nominal* printed size (each print is off by a drawn factor).
   IPPE returns the two solutions of the planar ambiguity. On ≈ 25 px tags the reprojection
   error does not tell them apart (the wrong one's is often the lower), so the first sight of
   a tag keeps the one whose normal is closer to the tag's expected normal, and later frames
   the one closer to the previous estimate of that tag (see ``RenderSpec.ambiguity_ratio``).
4. **Express it in F_w** through the reference tag: its pose in F_w was measured offline (with
   a drawn error); the camera's pose is ʷT̂_c = ʷT̂_ref · (ᶜT̂_ref)⁻¹, estimated from the first
   frame in which the reference tag is detected, then held (the camera does not move).

The platform tag's true pose includes its drawn mounting error, as in the statistical model.
Output: the same ``{name: ʷT̂_tag}`` mapping as the statistical camera, so every controller and
plant works with both. A tag not detected is absent.

Tag frame (both cameras): origin at the centre of the black square, z_tag the outward normal
(out of the printed face), x_tag to the right of the printed bitmap and y_tag up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping, Sequence

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from cdprfollow.errors import ModelError
from cdprfollow.sim.rng import require_generator
from cdprfollow.sim.sensors.camera import CameraSpec, TagSpec
from cdprfollow.model.spatial import make_pose, se3_inv, so3_exp

Array = NDArray[np.float64]

TAG_IDS: dict[str, int] = {"reference": 0, "start": 1, "target": 2, "mp": 3}
"""Tag ids of the tags of the built-in experiment; other names get ids from 10 on."""

FAMILIES: dict[str, tuple[int, int]] = {
    "36h11": (cv2.aruco.DICT_APRILTAG_36h11, 6), "36h10": (cv2.aruco.DICT_APRILTAG_36h10, 6),
    "25h9": (cv2.aruco.DICT_APRILTAG_25h9, 5), "16h5": (cv2.aruco.DICT_APRILTAG_16h5, 4),
}
"""AprilTag families: OpenCV's dictionary and the data cells per side."""

_PX_PER_CELL = 8
_SUPERSAMPLE = 4  # sub-pixels per pixel and axis when rendering a tag


@dataclass(frozen=True)
class RenderSpec:
    """How frames are rendered and how the calibration chain errs.

    Attributes:
        true_distortion: the lens' true distortion, OpenCV's model in normalised
            coordinates: k1 alone, or up to five coefficients (k1, k2, p1, p2, k3; missing
            ones 0); k1 = −0.1 is typical of a 6 mm lens on a 1/1.8" sensor. The calibration
            recovers it, with an error of ``CameraSpec.distortion_std`` on k1.
        family: the AprilTag family drawn and detected (a key of :data:`FAMILIES`).
        noise_std: sensor noise (gray levels, 0–255).
        blur_sigma: Gaussian blur of the frame (px); 0: none. 0.7 px: the point spread of a
            small 6 mm lens at f/2–f/4 slightly out of focus over the 1.2–1.7 m the tags span,
            on 10.6 µm (binned) pixels.
        exposure: gain applied to the scene (1: nominal).
        background: gray level of the (plain) background.
        platform_gray: gray level of the platform's body: 190, bare aluminium, lighter than the
            floor. On a dark body (90) the one-cell white margin of the 64 mm tag (≈ 3 px) lets
            the sub-pixel corner refinement snap to the margin's outer corner: measured depth
            jumps of 8–17 % between frames.
        reference_position_std: error of the reference tag's offline pose in F_w, per axis
            (m); 5 mm: a tag laid by hand on the cell's floor and measured against the frame
            with a tape or a ruler.
        reference_rotation_std: error of the reference tag's offline pose in F_w, rotation
            per axis (rad); 1°: its yaw set by eye against the frame's edges (it lies flat).
        ambiguity_ratio: IPPE's two solutions count as ambiguous when their reprojection
            errors are within this ratio; then the one closer to the tag's previous estimate
            is kept. The first time a tag is seen, the one whose normal is closer to its
            expected direction is kept whatever the errors (face up for world tags, as on a
            level platform for the platform tag): on ≈ 25 px tags the wrong solution's
            reprojection error is often within 1.5× of the right one's and can be 20× *lower*
            (measured on the default scene: 0.01 px against 0.2 px), so by default (∞) the
            previous estimate always decides, as a tracker does.
    """

    true_distortion: float | tuple[float, ...] = -0.1
    family: str = "36h11"
    noise_std: float = 2.0
    platform_gray: int = 190
    blur_sigma: float = 0.7
    exposure: float = 1.0
    background: int = 150
    reference_position_std: float = 5e-3
    reference_rotation_std: float = math.radians(1.0)
    ambiguity_ratio: float = math.inf

    def __post_init__(self) -> None:
        k = self.true_distortion
        coeffs = (k,) if isinstance(k, (int, float)) else tuple(k)
        if not (1 <= len(coeffs) <= 5 and all(math.isfinite(float(c)) for c in coeffs)):
            raise ModelError("RenderSpec.true_distortion: expected k1 or up to 5 finite "
                             f"coefficients (k1, k2, p1, p2, k3), got {k!r}")
        if self.family not in FAMILIES:
            raise ModelError(f"RenderSpec.family: expected one of {sorted(FAMILIES)}, got "
                             f"{self.family!r}")
        for name in ("noise_std", "blur_sigma", "reference_position_std",
                     "reference_rotation_std"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ModelError(f"RenderSpec.{name}: expected a finite value ≥ 0, got {v!r}")
        if not (math.isfinite(self.exposure) and self.exposure > 0.0):
            raise ModelError(f"RenderSpec.exposure: expected a value > 0, got {self.exposure!r}")
        for name in ("background", "platform_gray"):
            if not 0 <= getattr(self, name) <= 255:
                raise ModelError(f"RenderSpec.{name}: expected 0–255, got "
                                 f"{getattr(self, name)!r}")
        if not self.ambiguity_ratio >= 1.0:
            raise ModelError(f"RenderSpec.ambiguity_ratio: expected ≥ 1, got "
                             f"{self.ambiguity_ratio!r}")

    @property
    def distortion_coefficients(self) -> Array:
        """The true distortion as OpenCV's 5 coefficients (k1, k2, p1, p2, k3)."""
        k = self.true_distortion
        coeffs = [float(k)] if isinstance(k, (int, float)) else [float(c) for c in k]
        return np.array(coeffs + [0.0] * (5 - len(coeffs)))


def _cells(family: str) -> tuple[int, int]:
    """Cells per side of a tag of ``family``: the black square (data and black border) and
    the whole tag (with its one-cell white border)."""
    black = FAMILIES[family][1] + 2
    return black, black + 2


def tag_bitmap(tag_id: int, family: str = "36h11") -> NDArray[np.uint8]:
    """The bitmap of tag ``tag_id`` of ``family`` with its white border (8 px a cell; 80 × 80
    px for 36h11)."""
    dictionary = cv2.aruco.getPredefinedDictionary(FAMILIES[family][0])
    inner = cv2.aruco.generateImageMarker(dictionary, tag_id, _cells(family)[0] * _PX_PER_CELL)
    bordered = cv2.copyMakeBorder(inner, _PX_PER_CELL, _PX_PER_CELL, _PX_PER_CELL, _PX_PER_CELL,
                                  cv2.BORDER_CONSTANT, value=255)
    return np.asarray(bordered, dtype=np.uint8)  # already uint8: no copy


def _square(side: float) -> Array:
    """Corners of a centred square in its plane, OpenCV's order: TL, TR, BR, BL (y up)."""
    h = 0.5 * side
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


class RenderedCamera:
    """Renders the tags, detects them and estimates their poses (see the module docstring).

    Args:
        spec: the camera (true pose and intrinsics; its ``focal_std``,
            ``principal_point_std``, ``distortion_std``, ``size_std`` and ``mount_*`` stds
            set the calibration errors drawn per run).
        tags: the tags to look for (the reference tag is added by this class).
        rng: random generator of the per-run draws and the frame noise.
        reference_pose: true ʷT_ref of the reference tag.
        reference_size: printed size of the reference tag (m).
        render: rendering and calibration-chain parameters.
        platform_size: (length x_p, width y_p, height) of the platform's box (m); with
            ``platform_mounting`` the box is drawn, as an opaque occluder, in every frame: a
            tag behind it is hidden and not detected. None: no platform in the frames.
        platform_mounting: nominal ᵖT_tag of the platform tag (the pose the caller passes
            for it is the platform pose times this), from which the platform pose is found.
            F_p has its origin at the bottom-face centre and z_p down, so the box spans
            ``|x_p| ≤ L/2, |y_p| ≤ W/2, −H ≤ z_p ≤ 0``.
        platform_tag: name of the tag mounted on the platform.
        expected_normals: rough outward normal in F_w of each tag (unit or not), used only the
            first time a tag is seen, to choose between IPPE's two solutions; a tag not listed
            lies face up (+z_w), the platform tag (with ``platform_mounting``) is as on a
            level platform.
    """

    def __init__(self, spec: CameraSpec, tags: Sequence[TagSpec], rng: np.random.Generator,
                 reference_pose: ArrayLike, reference_size: float = 0.08,
                 render: RenderSpec | None = None,
                 platform_size: Sequence[float] | None = None,
                 platform_mounting: ArrayLike | None = None,
                 platform_tag: str = "mp",
                 expected_normals: Mapping[str, ArrayLike] | None = None) -> None:
        require_generator("RenderedCamera", rng)
        if (platform_size is None) != (platform_mounting is None):
            raise ModelError("RenderedCamera: give both platform_size and platform_mounting "
                             "(to draw the platform) or neither")
        self._box: Array | None = None
        self._tag_in_platform: Array | None = None
        self._platform_tag = platform_tag
        if platform_size is not None:
            size = np.asarray(platform_size, dtype=float)
            if size.shape != (3,) or not np.all(np.isfinite(size)) or np.any(size <= 0.0):
                raise ModelError("RenderedCamera: platform_size must be three positive lengths "
                                 f"(m), got {platform_size!r}")
            lx, ly, lz = size
            self._box = np.array([[sx * 0.5 * lx, sy * 0.5 * ly, z]
                                  for sx in (-1.0, 1.0) for sy in (-1.0, 1.0)
                                  for z in (-lz, 0.0)])
            self._tag_in_platform = se3_inv(np.asarray(platform_mounting, dtype=float))
        self.spec = spec
        self.render_spec = render if render is not None else RenderSpec()
        self._rng = rng
        r = self.render_spec
        tags = list(tags) + [TagSpec("reference", reference_size)]
        names = [t.name for t in tags]
        if len(set(names)) != len(names):
            raise ModelError(f"RenderedCamera: tag names must be unique, got {names}")
        next_id = 10
        self._ids: dict[str, int] = {}
        for t in tags:
            if t.name in TAG_IDS:
                self._ids[t.name] = TAG_IDS[t.name]
            else:
                self._ids[t.name] = next_id
                next_id += 1
        self._names = {i: n for n, i in self._ids.items()}
        self._specs = {t.name: t for t in tags}
        # per-run draws
        g = rng.standard_normal(5)
        self.k_true = np.array([[spec.fx, 0.0, spec.cx], [0.0, spec.fy, spec.cy], [0.0, 0.0, 1.0]])
        self.dist_true = r.distortion_coefficients
        f_err = 1.0 + g[0] * spec.focal_std
        self.k_est = np.array([[spec.fx * f_err, 0.0, spec.cx + g[1] * spec.principal_point_std],
                               [0.0, spec.fy * f_err, spec.cy + g[2] * spec.principal_point_std],
                               [0.0, 0.0, 1.0]])
        self.dist_est = self.dist_true.copy()
        self.dist_est[0] += g[3] * spec.distortion_std
        self._printed = {t.name: t.size * (1.0 + rng.standard_normal() * spec.size_std)
                         for t in tags}
        self._mount = {t.name: make_pose(so3_exp(rng.standard_normal(3) * spec.mount_rotation_std),
                                         rng.standard_normal(3) * spec.mount_position_std)
                       for t in tags if t.on_platform}
        self._ref_true = np.asarray(reference_pose, dtype=float)
        self.reference_offline = self._ref_true @ make_pose(
            so3_exp(rng.standard_normal(3) * r.reference_rotation_std),
            rng.standard_normal(3) * r.reference_position_std)
        self._cells_black, self._cells_total = _cells(r.family)
        self._bitmaps = {n: tag_bitmap(self._ids[n], r.family) for n in self._specs}
        self._opaque = np.full((self._cells_total * _PX_PER_CELL,) * 2, 1.0, np.float32)
        # Pixel centres sit at integer coordinates (OpenCV's convention in both the bitmap and
        # the image), so the bitmap's outer edges are at −0.5 and side − 0.5.
        side = self._cells_total * _PX_PER_CELL - 0.5
        self._bitmap_corners = np.array([[-0.5, -0.5], [side, -0.5], [side, side], [-0.5, side]],
                                        dtype=np.float32)
        self._cw = se3_inv(spec.pose)
        # Expected tag normals in F_c, only to choose between IPPE's two solutions the first
        # time a tag is seen (they differ by about twice the viewing angle, ≈ 90° at 45°): the
        # camera's installation orientation (known to a few degrees), the tags lying face up,
        # the platform's tag on a level platform.
        normals = {n: np.array([0.0, 0.0, 1.0]) for n in self._specs}
        if self._tag_in_platform is not None:
            level = np.diag([1.0, -1.0, -1.0])  # ʷR_p of a level platform (z_p down)
            normals[platform_tag] = level @ se3_inv(self._tag_in_platform)[:3, 2]
        for n, v in (expected_normals or {}).items():
            if n not in self._specs:
                raise ModelError(f"RenderedCamera: expected_normals names an unknown tag {n!r}")
            normals[n] = np.asarray(v, dtype=float)
        self._expected_normal_c = {n: self._cw[:3, :3] @ v for n, v in normals.items()}
        self._wc_est: Array | None = None
        self._previous: dict[str, Array] = {}
        dictionary = cv2.aruco.getPredefinedDictionary(FAMILIES[r.family][0])
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        # A refinement window of up to one cell (3 px at most): the default 0.3 cell leaves a
        # 0.3 px inward bias on ≈ 30 px tags, a larger window reaches into the data cells.
        params.cornerRefinementWinSize = 3
        params.relativeCornerRefinmentWinSize = 1.0
        self._detector = cv2.aruco.ArucoDetector(dictionary, params)
        self._noise = np.empty((spec.height, spec.width), dtype=np.int16)
        cv2.setRNGSeed(int(rng.integers(0, 2**31 - 1)))
        self.last_frame: NDArray[np.uint8] | None = None
        self.last_detections: dict[str, Array] = {}

    # -- rendering ------------------------------------------------------------------------------

    def _true_poses(self, true_tag_poses: Mapping[str, ArrayLike]) -> dict[str, Array]:
        poses = {"reference": self._ref_true}
        for name, pose in true_tag_poses.items():
            if name not in self._specs:
                raise ModelError(f"RenderedCamera: unknown tag {name!r}; known: "
                                 f"{sorted(self._specs)}")
            p = np.asarray(pose, dtype=float)
            poses[name] = p @ self._mount[name] if name in self._mount else p
        return poses

    def _platform_box(self, true_tag_poses: Mapping[str, ArrayLike]
                      ) -> tuple[float, NDArray[np.int32]] | None:
        """Depth of the platform box's centre (m) and its outline in the image (the convex hull
        of its eight projected corners, fixed point with 4 fractional bits), or None when
        there is no platform to draw (none configured, its tag absent, or a corner behind the
        camera)."""
        if self._box is None or self._platform_tag not in true_tag_poses:
            return None
        t_cp = self._cw @ np.asarray(true_tag_poses[self._platform_tag], dtype=float) \
            @ self._tag_in_platform  # ᶜT_p, the true platform pose
        corners_c = self._box @ t_cp[:3, :3].T + t_cp[:3, 3]
        if np.any(corners_c[:, 2] <= self.spec.min_depth):
            return None
        img, _ = cv2.projectPoints(corners_c, np.zeros(3), np.zeros(3), self.k_true,
                                   self.dist_true)
        hull = cv2.convexHull(np.round(img.reshape(-1, 2) * 16.0).astype(np.int32))
        return float(corners_c[:, 2].mean()), np.asarray(hull, dtype=np.int32)  # no copy

    def render(self, true_tag_poses: Mapping[str, ArrayLike]) -> NDArray[np.uint8]:
        """A grayscale frame (H × W, uint8) of the tags at their true poses, and of the
        platform's body (an opaque box hiding what is behind it) when it is configured."""
        spec, r = self.spec, self.render_spec
        frame = np.full((spec.height, spec.width), float(r.background), dtype=np.float32)
        poses = self._true_poses(true_tag_poses)
        cos_max = math.cos(spec.max_view_angle)
        order: list[tuple[float, str]] = []  # (depth, tag name or "" for the platform box)
        in_camera: dict[str, Array] = {}  # ᶜT_t of the tags to draw
        box_depth = self._platform_box(true_tag_poses)
        if box_depth is not None:
            order.append((box_depth[0], ""))
        for name, pose in poses.items():
            t_ct = self._cw @ pose
            to_cam = -t_ct[:3, 3]
            depth = t_ct[2, 3]
            if depth <= spec.min_depth:
                continue
            if t_ct[:3, 2] @ to_cam <= cos_max * np.linalg.norm(to_cam):
                continue  # facing away or edge-on
            if name == self._platform_tag and box_depth is not None:
                depth = min(depth, box_depth[0] - 1e-6)  # on the box's face: drawn over it
            order.append((depth, name))
            in_camera[name] = t_ct
        for _, name in sorted(order, key=lambda o: o[0], reverse=True):  # far first
            if not name:
                assert box_depth is not None  # "" is queued only with the box
                cv2.fillConvexPoly(frame, box_depth[1], float(r.platform_gray), cv2.LINE_8, 4)
                continue
            t_ct = in_camera[name]
            side = self._printed[name] * self._cells_total / self._cells_black
            corners = _square(side)
            rvec, _ = cv2.Rodrigues(t_ct[:3, :3])
            img_pts, _ = cv2.projectPoints(corners, rvec, t_ct[:3, 3], self.k_true,
                                           self.dist_true)
            img_pts = img_pts.reshape(4, 2)
            x0, y0 = np.floor(img_pts.min(axis=0)).astype(int) - 1
            x1, y1 = np.ceil(img_pts.max(axis=0)).astype(int) + 2
            x0, y0 = max(x0, 0), max(y0, 0)
            x1, y1 = min(x1, spec.width), min(y1, spec.height)
            if x1 - x0 < 2 or y1 - y0 < 2:
                continue
            # Warp into a supersampled patch, then average each pixel's area (INTER_AREA), as
            # a sensor integrates light: edges land at sub-pixel positions instead of being
            # quantised to pixel centres (which would bias the detected corners by ±0.5 px).
            ss = _SUPERSAMPLE
            dst = (img_pts - [x0, y0] + 0.5) * ss - 0.5
            h = cv2.getPerspectiveTransform(self._bitmap_corners, dst.astype(np.float32))
            size_ss = ((x1 - x0) * ss, (y1 - y0) * ss)
            patch = cv2.warpPerspective(self._bitmaps[name], h, size_ss,
                                        flags=cv2.INTER_LINEAR).astype(np.float32)
            mask = cv2.warpPerspective(self._opaque, h, size_ss,
                                       flags=cv2.INTER_LINEAR).astype(np.float32)
            size = (x1 - x0, y1 - y0)
            patch = np.asarray(cv2.resize(patch * mask, size, interpolation=cv2.INTER_AREA),
                               dtype=np.float32)  # already float32: no copy
            alpha = cv2.resize(mask, size, interpolation=cv2.INTER_AREA)
            roi = frame[y0:y1, x0:x1]
            roi[:] = roi * (1.0 - alpha) + patch
        if r.exposure != 1.0:
            frame *= r.exposure
        if r.blur_sigma > 0.0:
            frame = np.asarray(cv2.GaussianBlur(frame, (0, 0), r.blur_sigma),
                               dtype=np.float32)  # already float32: no copy
        if r.noise_std > 0.0:
            # cv2's stubs type mean and stddev as arrays; randn takes scalars too.
            cv2.randn(self._noise, 0.0, r.noise_std)  # type: ignore[call-overload]
            frame += self._noise
        return np.clip(frame, 0, 255).astype(np.uint8)

    # -- detection and pose ---------------------------------------------------------------------

    def detect(self, frame: NDArray[np.uint8]) -> dict[str, Array]:
        """Corners (4 × 2 px, TL TR BR BL) of every known tag detected in ``frame``."""
        corners, ids, _ = self._detector.detectMarkers(frame)
        found: dict[str, Array] = {}
        if ids is None:
            return found
        for c, i in zip(corners, ids.ravel().tolist()):
            name = self._names.get(int(i))
            if name is not None:
                found[name] = c.reshape(4, 2).astype(np.float64)
        return found

    def _pose_in_camera(self, name: str, corners: Array) -> Array | None:
        obj = _square(self._specs[name].size)  # the nominal printed size
        n, rvecs, tvecs, errors = cv2.solvePnPGeneric(
            obj, corners, self.k_est, self.dist_est, flags=cv2.SOLVEPNP_IPPE_SQUARE)
        if n == 0:
            return None
        errs = np.asarray(errors, dtype=float).ravel()
        cands = []
        for rv, tv in zip(rvecs, tvecs):
            rot, _ = cv2.Rodrigues(rv)
            cands.append(make_pose(rot, tv.ravel()))
        best = int(np.argmin(errs))
        if len(cands) == 2 and name not in self._previous:
            # First sight: the solution whose normal is closer to the expected one (the two
            # differ by ≈ 2φ, the expected normal is within ≈ 30° of the true one).
            expected = self._expected_normal_c[name]
            best = int(np.argmax([float(c[:3, 2] @ expected) for c in cands]))
        elif len(cands) == 2 and errs[1 - best] <= self.render_spec.ambiguity_ratio * errs[best]:
            prev = self._previous[name]  # the tag moves little between frames
            best = int(np.argmin([np.linalg.norm(c[:3, :3] - prev[:3, :3]) for c in cands]))
        return cands[best]

    def observe(self, true_tag_poses: Mapping[str, ArrayLike]) -> dict[str, Array]:
        """Estimated ʷT̂_tag of every tag detected in a freshly rendered frame.

        Args:
            true_tag_poses: true ʷT_tag by name (the platform tag with its nominal mounting).

        Raises:
            ModelError: the reference tag has never been detected, so the camera's pose in F_w
                is unknown (move the camera or the reference tag into view).
        """
        frame = self.render(true_tag_poses)
        found = self.detect(frame)
        self.last_frame, self.last_detections = frame, found
        in_camera = {}
        for name, corners in found.items():
            pose = self._pose_in_camera(name, corners)
            if pose is not None:
                in_camera[name] = pose
                self._previous[name] = pose
        if self._wc_est is None:
            if "reference" not in in_camera:
                raise ModelError(
                    "RenderedCamera: the reference tag is not detected in the first frame, so "
                    "the camera's pose in F_w cannot be estimated; put it in view")
            self._wc_est = self.reference_offline @ se3_inv(in_camera["reference"])
        return {name: self._wc_est @ pose for name, pose in in_camera.items()
                if name != "reference"}

    @property
    def estimated_pose(self) -> Array | None:
        """ʷT̂_c, once estimated from the reference tag."""
        return self._wc_est

    def draw_detections(self) -> NDArray[np.uint8]:
        """The last frame in colour with the detected corners and tag names drawn."""
        if self.last_frame is None:
            raise ModelError("RenderedCamera.draw_detections: no frame rendered yet")
        img = cv2.cvtColor(self.last_frame, cv2.COLOR_GRAY2BGR)
        for name, c in self.last_detections.items():
            pts = c.astype(np.int32).reshape(-1, 1, 2)
            cv2.polylines(img, [pts], True, (0, 200, 0), 1, cv2.LINE_AA)
            cv2.circle(img, tuple(int(v) for v in c[0]), 2, (0, 0, 255), -1)
            cv2.putText(img, name, (int(c[:, 0].min()), int(c[:, 1].min()) - 4),
                        cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 120, 255), 1, cv2.LINE_AA)
        return np.asarray(img, dtype=np.uint8)  # already uint8: no copy
