"""A shifted observation domain: a second, **simulated** camera that the models never saw (issue 28).

Figure 3 of the paper pre-trains the masker on simulated images and fine-tunes it on a little real data,
recorded by a UR5 under a Primesense Carmine RGB-D camera in varied lighting and projected to a bird's-eye
view (§4.2, §5.1, App. B.2). Those logs are not available offline. This module is the stand-in: the same
PyBullet scene, seen through a camera that differs from the training renderer in the ways the paper's real
camera does. It is simulated, and everything made with it says so (``"domain": "shifted (simulated)"``).

:class:`ShiftedDomain` holds one named parameter per effect, each with the physical cause it stands for:

* **Depth**, as a structured-light sensor measures it: range quantisation that grows with the square of the
  range (disparity steps), holes where the sensor gets no return (block edges, and the band beside a raised
  edge that the projector cannot light), speckle noise that also grows with range, and a small tilt and
  offset of the projected table plane (an imperfect extrinsic calibration).
* **Colour**: a white balance and exposure drawn per scene (the varied lighting), vignetting, sensor noise,
  mild defocus blur, and a textured table top.
* **Geometry**: the rig's camera off by about 1 cm and 1 degree, fixed for the rig as a mount's error is, plus
  a jitter of 2 mm and 0.1 degree from scene to scene. As on a real rig, the heightmap is projected with the
  calibrated pose (:mod:`lgm_lite.world.calibration` measures it from the camera's own images of a target), so
  what remains is the calibration's residual and the jitter; ``calibrate=False`` shows the uncalibrated views.
* **The arm**: the gripper, or its shadow, at an edge of the image, where the real camera saw it.

Everything is seeded: :meth:`ShiftedDomain.scene` draws a scene's lighting, pose, table, plane and arm from
``(seed, scene seed)``, and :meth:`ShiftedDomain.apply` a frame's noise from ``(seed, scene seed, frame)``;
the same seeds give the same images. It costs a few milliseconds on top of a render
(``python -m lgm_lite.world.bench`` has no part in it; ``tests/test_domain.py`` checks the effects).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace

import numpy as np

from lgm_lite.world.camera import CAMERA_HEIGHT, Observation
from lgm_lite.world.errors import WorldError
from lgm_lite.world.geometry import Workspace

DOMAINS = ("sim", "shifted")
"""The observation domains: the training renderer, and the shifted (simulated) camera of this module."""
RIG_SEED = 0
"""The seed of the one rig that ``domain="shifted"`` names (:func:`make_domain`)."""
LABEL = "shifted (simulated)"
"""How results, plots and files name the shifted domain: always as simulated."""
TABLE_HEIGHT = 0.003
"""Pixels lower than this (m) are the table top, where the texture goes."""
CALIBRATIONS: dict = {}
"""Each domain's calibration per workspace in this process, with its resampling index (a rig is calibrated once)."""
EFFECTS: dict[str, tuple[str, ...]] = {
    "quantisation": ("depth_step_at_1m",),
    "speckle": ("speckle_at_1m",),
    "holes": ("edge_hole_rate", "shadow_pixels"),
    "plane": ("plane_tilt_deg", "plane_offset"),
    "lighting": ("white_balance", "exposure_stops"),
    "vignetting": ("vignetting",),
    "sensor-noise": ("sensor_noise",),
    "blur": ("blur_sigma",),
    "table": ("table_texture",),
    "pose": ("pose_shift", "pose_turn_deg", "pose_jitter", "pose_jitter_deg"),
    "arm": ("arm_in_view",),
}
"""The shifted camera's effects by name, each with the :class:`ShiftedDomain` parameters that make it: the
unit of the per-effect ablations (:meth:`ShiftedDomain.only`, ``spotq eval --effects``)."""


@dataclass(frozen=True)
class ShiftedDomain:
    """The shifted camera's parameters (defaults: a Carmine-like sensor at 1 m, in a lab with varied light)."""

    seed: int = 0
    # -- depth: a structured-light sensor
    depth_step_at_1m: float = 0.002
    """Range quantisation at 1 m (m): the sensor quantises disparity (inverse range), so the step in range
    grows with range squared (this many metres at 1 m, a quarter of it at 0.5 m)."""
    speckle_at_1m: float = 0.0015
    """Standard deviation of the range noise at 1 m (m), also growing with range squared (speckle)."""
    edge_jump: float = 0.012
    """A height step larger than this (m) between neighbouring pixels is an edge: the sensor's pattern breaks up."""
    edge_hole_rate: float = 0.5
    """The share of edge pixels that come back with no depth (a hole, read as 0)."""
    shadow_pixels: int = 3
    """Width of the band beside a raised edge that the projector, 7.5 cm beside the camera, cannot light: no depth."""
    plane_tilt_deg: float = 0.4
    """Standard deviation of the tilt of the projected table plane (degrees): the extrinsic calibration's error."""
    plane_offset: float = 0.002
    """Standard deviation of the plane's offset in height (m)."""
    # -- colour
    white_balance: float = 0.08
    """Standard deviation of each colour channel's gain around 1, per scene (the colour of the room's light)."""
    exposure_stops: float = 0.3
    """Standard deviation of the exposure, in stops, per scene (how bright the room is)."""
    vignetting: float = 0.25
    """The share of brightness lost at the image's corners (the lens)."""
    sensor_noise: float = 3.0
    """Standard deviation of the sensor's noise per pixel and channel, in 8-bit levels."""
    blur_sigma: float = 0.7
    """Gaussian defocus blur, in pixels."""
    table_texture: float = 10.0
    """Amplitude of the table top's grain, in 8-bit levels (a wooden or laminate table, not a flat colour)."""
    # -- geometry
    pose_shift: float = 0.01
    """Standard deviation of the rig's camera position error across the table (m): drawn once per rig (``seed``),
    as a mount's error is, and the same in every scene."""
    pose_turn_deg: float = 1.0
    """Standard deviation of the rig's rotation error about the vertical and in its tilt (degrees), per rig."""
    pose_jitter: float = 0.002
    """Standard deviation of the camera's position change from scene to scene (m): the mount knocked or re-seated."""
    pose_jitter_deg: float = 0.1
    """Standard deviation of its rotation change from scene to scene (degrees)."""
    calibrate: bool = True
    """Whether the heightmap is projected with the rig's calibrated pose (:mod:`lgm_lite.world.calibration`), as a
    real rig's is; False shows the views as the uncalibrated mount projects them."""
    # -- the arm
    arm_in_view: float = 0.8
    """Probability that a scene shows the gripper (half of them) or its shadow (the other half) at an image edge."""
    cache: dict = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            if name in ("seed", "cache", "calibrate"):
                continue
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise WorldError(f"ShiftedDomain {name}={value!r}; expected a finite number >= 0")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise WorldError(f"ShiftedDomain seed={self.seed!r}; expected a non-negative integer")
        if self.arm_in_view > 1 or self.edge_hole_rate > 1:
            raise WorldError("ShiftedDomain arm_in_view and edge_hole_rate are probabilities; expected them in [0, 1]")

    def only(self, effects: list[str] | tuple[str, ...]) -> ShiftedDomain:
        """This domain with only ``effects`` (names of :data:`EFFECTS`) left on: every other effect's parameters
        are 0. An unknown name is one line of :class:`WorldError`."""
        unknown = [name for name in effects if name not in EFFECTS]
        if unknown:
            raise WorldError(f"shifted-domain effect {unknown[0]!r} is unknown; expected some of {', '.join(EFFECTS)}")
        off = {param: 0 for name, params in EFFECTS.items() if name not in effects for param in params}
        return replace(self, cache={}, **off)

    # -- per scene ------------------------------------------------------------------------------------------------
    def scene(self, scene_seed: int, workspace: Workspace) -> SceneShift:
        """What stays fixed for one scene: its light, the camera's pose error, the plane, the table and the arm
        (drawn from ``(seed, scene_seed)``), with the per-pixel maps they make, computed once per scene."""
        rng = np.random.default_rng([self.seed, int(scene_seed), 28])
        n = workspace.pixels
        gains = np.clip(1 + self.white_balance * rng.standard_normal(3), 0.5, 1.5)
        gains = gains * 2.0 ** (self.exposure_stops * rng.standard_normal())
        tilt = np.radians(self.plane_tilt_deg) * rng.standard_normal(2)
        offset = self.plane_offset * rng.standard_normal()
        rig_shift, rig_turn = self.rig_error()
        shift = rig_shift + self.pose_jitter * rng.standard_normal(2)
        turn = rig_turn + np.radians(self.pose_jitter_deg) * rng.standard_normal(3)
        arm = None
        if rng.random() < self.arm_in_view:
            arm = ("gripper" if rng.random() < 0.5 else "shadow", int(rng.integers(4)), float(rng.uniform(0.2, 0.8)))
        span = np.linspace(-0.5, 0.5, n, dtype=np.float32) * workspace.size
        cols, rows = np.meshgrid(span, -span)
        plane = (np.tan(tilt[0]) * cols + np.tan(tilt[1]) * rows + offset).astype(np.float32)
        texture = _table_grain(rng, n)[..., None] * (self.table_texture * np.array(TABLE_TINT, np.float32))
        arm_maps = _arm_maps(arm, n)
        gain_map = self._vignette(n)[..., None] * gains.astype(np.float32)
        if arm_maps is not None and arm_maps[2] is not None:  # the gripper's shadow: a fixed darkening, like the lens's
            gain_map = gain_map * arm_maps[2]
        gain_map = np.ascontiguousarray(gain_map * np.float32(_blur_taps(self.blur_sigma)[0] ** 2))
        # the sensor's noise: fields per scene, a bit larger than the image; each frame reads them from its own
        # random offset and sign, far cheaper than a fresh draw: colour (in 8-bit levels, with +0.5 for rounding
        # folded in, one field per sign), range, and holes
        m = n + NOISE_MARGIN
        colour_noise = rng.standard_normal((m, m, 3), dtype=np.float32) * np.float32(self.sensor_noise)
        depth_noise = rng.standard_normal((2, m, m), dtype=np.float32)
        noise = (colour_noise + np.float32(0.5), np.float32(0.5) - colour_noise, depth_noise[0], depth_noise[1])
        return SceneShift(gain_map, tilt, float(offset), shift, turn, plane, texture, arm, arm_maps, noise)

    def rig_error(self) -> tuple[np.ndarray, np.ndarray]:
        """The rig's fixed pose error, drawn from ``seed`` alone: position across the table (m) and rotation about
        the vertical, then the tilts about x and y (radians)."""
        rng = np.random.default_rng([self.seed, 27])
        return self.pose_shift * rng.standard_normal(2), np.radians(self.pose_turn_deg) * rng.standard_normal(3)

    def calibrated(self, obs: Observation, workspace: Workspace) -> Observation:
        """``obs`` projected with the rig's calibrated pose (:func:`lgm_lite.world.calibration.calibrate`, run once
        per domain and workspace and cached), or as it is when calibration is off or the pose has no error."""
        pose = (self.pose_shift, self.pose_turn_deg, self.pose_jitter, self.pose_jitter_deg)
        if not self.calibrate or not any(pose):
            return obs
        key = (self, workspace)  # the cache field is left out of the key: equal domains share their calibration
        if key not in CALIBRATIONS:
            from lgm_lite.world.calibration import calibrate

            fitted = calibrate(self, workspace)
            CALIBRATIONS[key] = (fitted, fitted.source_index())
        fitted, index = CALIBRATIONS[key]
        return fitted.correct(obs, index)

    def view_matrix(self, workspace: Workspace, shift: SceneShift) -> list[float]:
        """The camera's view matrix, off by the scene's pose error (the projection itself is unchanged)."""
        import pybullet as p

        yaw, tilt_x, tilt_y = shift.turn
        eye = np.array([workspace.center_x + shift.shift[0], workspace.center_y + shift.shift[1], CAMERA_HEIGHT])
        target = eye + np.array([math.tan(tilt_y), math.tan(tilt_x), -1.0]) * CAMERA_HEIGHT
        target[2] = 0.0
        up = [-math.sin(yaw), math.cos(yaw), 0.0]
        return p.computeViewMatrix(cameraEyePosition=eye.tolist(), cameraTargetPosition=target.tolist(),
                                   cameraUpVector=up)  # fmt: skip

    # -- per frame ------------------------------------------------------------------------------------------------
    def apply(self, obs: Observation, shift: SceneShift, frame: int, scene_seed: int) -> Observation:
        """``obs`` as the shifted camera sees it, frame ``frame`` of the scene: its depth and colour effects, the
        frame's noise drawn from ``(seed, scene_seed, frame)``. The block ids stay the truth (the labels).

        It is cheap (the issue's bar is 5 ms on top of a render, ``python -m lgm_lite world domain --json``): the
        per-scene factors (light, vignetting, the arm's shadow, the blur's scale) are one gain map, the noise is
        read from per-scene fields, and the colour is worked on in place in scratch buffers kept between frames
        (a fresh image-sized array costs as much as an operation on it)."""
        rng = np.random.default_rng([self.seed, int(scene_seed), int(frame), 29])
        n = obs.depth.shape[0]
        dy, dx = rng.integers(0, NOISE_MARGIN + 1, 2)
        positive = rng.random() < 0.5  # the frame reads the noise fields with this sign
        plus, minus, range_noise, hole_noise = (field[dy : dy + n, dx : dx + n] for field in shift.noise)
        height = obs.depth.astype(np.float32)
        holes = self._holes(height, hole_noise, positive)
        colour = self._colour(obs, height, shift, plus if positive else minus)
        height += shift.plane
        if shift.arm_maps is not None and shift.arm_maps[0] is not None:  # the gripper: tall in the heightmap
            height.reshape(-1)[shift.arm_maps[0]] = GRIPPER_HEIGHT
        height = self._sensor_depth(height, range_noise, positive)
        np.putmask(height, holes, 0.0)
        return Observation(color=colour, depth=np.maximum(height, 0.0, out=height), ids=obs.ids)

    def _colour(self, obs: Observation, height: np.ndarray, shift: SceneShift, noise: np.ndarray) -> np.ndarray:
        """The colour image through the shifted camera: the table's grain, the gripper's dark body, the scene's
        light and the lens (one gain map), defocus blur, then the sensor's noise (``noise``, with the +0.5 that
        rounds to 8 bits) and the 8-bit clip."""
        colour, spare, mask = self._scratch(obs.color.shape)
        np.copyto(colour, obs.color)
        if self.table_texture > 0:
            table = (obs.ids < 0) & (height < TABLE_HEIGHT)
            np.stack((table, table, table), axis=-1, out=mask)  # a 3-channel mask: no slow broadcast
            colour += np.multiply(shift.texture, mask, out=spare)
        if shift.arm_maps is not None and shift.arm_maps[0] is not None:
            body, tone, _ = shift.arm_maps
            colour.reshape(-1, 3)[body] = tone  # flat indices: far cheaper than a boolean mask
        colour *= shift.gain_map
        colour = _blur_unscaled(colour, self.blur_sigma, spare)
        colour += noise
        np.clip(colour, 0, 255, out=colour)
        return colour.astype(np.uint8)

    def _scratch(self, shape: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Two float32 colour buffers and a 3-channel mask of ``shape``, made once and reused by every frame."""
        key = ("scratch", shape)
        if key not in self.cache:
            self.cache[key] = (np.empty(shape, np.float32), np.empty(shape, np.float32), np.empty(shape, bool))
        return self.cache[key]

    def _holes(self, height: np.ndarray, normal: np.ndarray, positive: bool = True) -> np.ndarray:
        """Pixels with no depth: some at edges (the pattern breaks up) and the projector's shadow beside them.
        ``normal`` is unit normal noise per pixel, read with its sign flipped unless ``positive``.

        The neighbour tests run on the flat image (one array operation each, not one per row); where a flat
        neighbour lies across a row's end, :meth:`_row_ends` masks it out."""
        n_rows, n = height.shape
        jump, flat = self.edge_jump, height.reshape(-1)
        step_x = flat[1:] - flat[:-1]  # the rise from each pixel to its right-hand neighbour
        step_x[n - 1 :: n] = 0.0  # ... which the last pixel of a row does not have
        edges = np.zeros(flat.shape, bool)
        dx = np.abs(step_x) > jump
        edges[1:] |= dx
        edges[:-1] |= dx
        dy = np.abs(flat[n:] - flat[:-n]) > jump
        edges[n:] |= dy
        edges[:-n] |= dy
        rate = _normal_quantile(self.edge_hole_rate)
        noise = normal.reshape(-1) if normal.flags.c_contiguous else normal.ravel()
        holes = edges & ((noise < rate) if positive else (noise > -rate))  # each edge pixel at that rate
        # the projector sits to the camera's +x (image right): the band just right of a drop in height is unlit
        drop = np.zeros(flat.shape, bool)
        np.less(step_x, -jump, out=drop[1:])
        for k in range(int(self.shadow_pixels)):
            holes[k:] |= drop[: flat.size - k] & self._row_ends(n_rows, n, k) if k else drop
        return holes.reshape(height.shape)

    def _row_ends(self, n_rows: int, n: int, k: int) -> np.ndarray:
        """For a shift of ``k`` pixels along the flat image: True where the source pixel, ``k`` before, is in the
        same row (cached per shape)."""
        key = ("row ends", n_rows, n, k)
        if key not in self.cache:
            self.cache[key] = (np.arange(k, n_rows * n) % n) >= k
        return self.cache[key]

    def _vignette(self, n: int) -> np.ndarray:
        key = ("vignette", n)
        if key not in self.cache:
            r = np.linspace(-1, 1, n, dtype=np.float32)
            self.cache[key] = 1 - self.vignetting * (r[None, :] ** 2 + r[:, None] ** 2) / 2
        return self.cache[key]

    def _sensor_depth(self, height: np.ndarray, normal: np.ndarray, positive: bool = True) -> np.ndarray:
        """The heightmap through a structured-light range measurement: speckle (``normal``: unit normal noise per
        pixel, its sign flipped unless ``positive``), then quantisation. ``height`` is overwritten: the result."""
        rng_m = np.subtract(CAMERA_HEIGHT, height, out=height)  # range from the camera, in place (as below)
        speckle = np.square(rng_m)
        speckle *= np.float32(self.speckle_at_1m if positive else -self.speckle_at_1m)
        speckle *= normal
        rng_m += speckle
        if self.depth_step_at_1m > 0:  # disparity (inverse range) is what is quantised: range steps grow as range²
            step = np.float32(self.depth_step_at_1m)  # 1/m: a step of 2 mm at 1 m, 0.5 mm at 0.5 m
            disparity = np.reciprocal(np.maximum(rng_m, 0.05, out=rng_m), out=rng_m)
            disparity /= step
            np.round(disparity, out=disparity)
            disparity *= step
            rng_m = np.reciprocal(disparity, out=disparity)
        return np.subtract(CAMERA_HEIGHT, rng_m, out=rng_m)


@dataclass(frozen=True)
class SceneShift:
    """One scene's draw of :class:`ShiftedDomain`: plane tilt (x, y, radians) and offset (m), camera shift (m)
    and turn (yaw, tilt about x and y, radians), the arm (``(kind, edge 0-3, place along it)`` or None), and
    the maps they make: colour gain per pixel (light, vignetting, the arm's shadow and the blur's scale), plane
    height, table texture, and the arm's ``(pixels as flat indices, colour, shadow factor)``; and the scene's
    noise fields (colour noise in 8-bit levels plus 0.5, and its negative plus 0.5; then unit normal range and
    hole noise), from which each frame reads its own window."""

    gain_map: np.ndarray
    tilt: np.ndarray
    offset: float
    shift: np.ndarray
    turn: np.ndarray
    plane: np.ndarray
    texture: np.ndarray
    arm: tuple[str, int, float] | None
    arm_maps: tuple | None
    noise: tuple[np.ndarray, np.ndarray, np.ndarray]


def _table_grain(rng: np.random.Generator, n: int) -> np.ndarray:
    """A table top's grain in -1..1: long streaks along a random direction over a soft mottle."""
    angle = rng.uniform(0, math.pi)
    rows, cols = np.mgrid[0:n, 0:n].astype(np.float32)
    along = cols * math.cos(angle) + rows * math.sin(angle)
    grain = np.zeros((n, n), np.float32)
    for _ in range(3):
        grain += np.sin(along * rng.uniform(0.05, 0.4) + rng.uniform(0, 2 * math.pi)).astype(np.float32)
    coarse = rng.standard_normal((8, 8)).astype(np.float32)
    mottle = np.kron(coarse, np.ones((n // 8 + 1, n // 8 + 1), np.float32))[:n, :n]
    grain = grain / 3 + 0.5 * _blur(mottle[..., None], 4.0)[..., 0]
    return np.clip(grain / max(float(np.abs(grain).max()), 1e-6), -1, 1)


@functools.lru_cache(maxsize=8)
def _blur_taps(sigma: float) -> np.ndarray:
    """The normalised taps of :func:`_blur`, centre first: ``round(1.5 sigma)`` pixels each side (at least 1);
    ``[1.0]`` for no blur."""
    if sigma <= 0:
        taps = np.ones(1, np.float32)
        taps.flags.writeable = False
        return taps
    radius = max(1, int(round(1.5 * sigma)))
    taps = np.exp(-(np.arange(radius + 1) ** 2) / (2 * sigma**2)).astype(np.float32)
    taps /= taps[0] + 2 * taps[1:].sum()
    taps.flags.writeable = False  # cached: shared by every caller
    return taps


def _blur(image: np.ndarray, sigma: float) -> np.ndarray:
    """A separable Gaussian blur of an ``(n, n, c)`` float32 image with :func:`_blur_taps`, edges repeated."""
    blurred = _blur_unscaled(np.array(image, np.float32), sigma, np.empty(image.shape, np.float32))
    return blurred * np.float32(_blur_taps(sigma)[0] ** 2)


def _blur_unscaled(image: np.ndarray, sigma: float, spare: np.ndarray) -> np.ndarray:
    """:func:`_blur` **up to the factor** ``taps[0]²``, in place: the hot path of :meth:`ShiftedDomain.apply`.
    Each pass adds a pixel's neighbours scaled by ``taps[k] / taps[0]`` to it, three array operations per axis at
    the usual radius of 1; :meth:`ShiftedDomain.scene` folds the factor into the gain map that comes before the
    blur, so that the image leaves the two at its true brightness. ``image`` (C-contiguous) and ``spare``, of its
    shape, are both overwritten; the result is ``image``."""
    taps = _blur_taps(sigma)
    if len(taps) > 1:
        _blur_axis(image, taps[1:] / taps[0], 0, out=spare)
        _blur_axis(spare, taps[1:] / taps[0], 1, out=image)
    return image


def _blur_axis(image: np.ndarray, ratios: np.ndarray, axis: int, out: np.ndarray) -> None:
    """One pass of :func:`_blur_unscaled` along ``axis`` (0: rows, 1: columns) of a C-contiguous image, into
    ``out``: ``x[i] + sum_k ratios[k-1] (x[i-k] + x[i+k])``, a neighbour beyond the border read as the edge pixel.

    The neighbours' sum is one operation on the flat buffer (a neighbour along ``axis`` is a fixed number of
    elements away), far faster than on 2-D slices; the ``k`` pixels at each border, where the flat sum reads
    across a row's end, are then written again from the edge pixel."""
    n, size = image.shape[axis], image.size
    step = image.strides[axis] // image.itemsize  # elements between neighbours along the axis
    flat, x = image.reshape(-1), np.moveaxis(image, axis, 0)
    for k, ratio in enumerate(ratios, 1):
        pair = out if k == 1 else np.empty_like(image)
        if n > 2 * k:
            np.add(flat[: size - 2 * k * step], flat[2 * k * step :], out=pair.reshape(-1)[k * step : size - k * step])
        p, edge = np.moveaxis(pair, axis, 0), min(k, n)
        p[:edge] = x[:1] + x[np.minimum(np.arange(edge) + k, n - 1)]
        p[n - edge :] = x[np.maximum(np.arange(n - edge, n) - k, 0)] + x[n - 1 :]
        pair *= np.float32(ratio)
        if k > 1:
            out += pair
    out += image


GRIPPER_HEIGHT = 0.30
"""How high the gripper hangs above the table when the camera sees it (m): tall in the heightmap."""


NOISE_MARGIN = 32
"""How much larger than the image a scene's noise field is: the range of each frame's window offset (pixels)."""


def _normal_quantile(p: float) -> float:
    """The value a unit normal falls below with probability ``p`` (so that ``normal < q`` holds at rate ``p``)."""
    from statistics import NormalDist

    return -math.inf if p <= 0 else math.inf if p >= 1 else NormalDist().inv_cdf(p)


TABLE_TINT = (1.0, 0.8, 0.55)
"""The table grain's colour: warmer than grey, as wood or laminate is."""


def _arm_maps(arm: tuple[str, int, float] | None, n: int) -> tuple | None:
    """The gripper's pixels (flat indices) and colour, or its shadow's brightness factor, coming in from one edge
    of the image."""
    if arm is None:
        return None
    kind, edge, where = arm
    rows, cols = np.mgrid[0:n, 0:n].astype(np.float32)
    depth_in = [rows, cols, n - 1 - rows, n - 1 - cols][edge]  # distance from that edge
    across = [cols, rows, cols, rows][edge] - where * n
    if kind == "gripper":
        wrist = (depth_in < 0.09 * n) & (np.abs(across) < 0.08 * n)
        fingers = (depth_in < 0.16 * n) & (np.abs(np.abs(across) - 0.055 * n) < 0.018 * n)
        body = wrist | fingers
        tone = np.array([62.0, 64.0, 68.0], np.float32) + 20.0 * (across[body] / n)[:, None]
        return np.flatnonzero(body), tone, None
    fall = 1 - 0.45 * np.exp(-((depth_in / (0.12 * n)) ** 2) - (across / (0.12 * n)) ** 2)
    return None, None, fall.astype(np.float32)[..., None]


def check_effects(effects: list[str] | tuple[str, ...] | None) -> None:
    """Refuse an effect name :data:`EFFECTS` lacks, in one line of :class:`WorldError`."""
    if effects is not None:
        ShiftedDomain().only(effects)


def domain_label(domain: str | None) -> str:
    """How results name a camera domain: ``"sim"``, or :data:`LABEL`, which says the shifted camera is simulated."""
    return "sim" if domain in (None, "sim") else LABEL


def make_domain(domain: str | ShiftedDomain | None,
                effects: list[str] | tuple[str, ...] | None = None) -> ShiftedDomain | None:  # fmt: skip
    """``"sim"`` or None: the training renderer (None); ``"shifted"``: the rig, ``ShiftedDomain(seed=RIG_SEED)``,
    with only ``effects`` on when given (:meth:`ShiftedDomain.only`); or the domain itself. Anything else is one
    line of :class:`WorldError`. Every world, dataset and trial of ``"shifted"`` sees through the same rig, as the
    paper's real data came from one robot; its scenes differ by their own draws (:meth:`ShiftedDomain.scene`)."""
    if domain is None or domain == "sim":
        if effects is not None:
            raise WorldError("effects were given for the sim domain; they belong to --domain shifted")
        return None
    if isinstance(domain, ShiftedDomain):
        return domain if effects is None else domain.only(effects)
    if domain == "shifted":
        rig = ShiftedDomain(seed=RIG_SEED)
        return rig if effects is None else rig.only(effects)
    raise WorldError(f"observation domain {domain!r} is unknown; expected one of {', '.join(DOMAINS)}")
