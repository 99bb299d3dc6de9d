"""The overhead camera (Section 2.2): coloured tags found in a frame and mapped to the floor.

JAW-I carries a yellow tag on its head and a green tag on each body link; the target is red
and the obstacles blue. :class:`TagDetector` thresholds a frame in HSV (OpenCV), takes the
connected blobs of each colour, and maps their centres to the floor (metres) through a
homography calibrated from known floor points (:meth:`TagDetector.calibrate`, OpenCV's
``findHomography``). Link poses: the head tag, then the body tags chained from it by nearest
neighbour; each link's yaw points from the link behind it to the one ahead (central
differences). Objects: a blob's floor area gives its radius. :class:`TagCamera` reads frames
from OpenCV's capture (a device index or a video file) and implements ``detect()`` for
:class:`~robots.jaw_i.robot.JawI`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robots.errors import RobotError
from robots.protocol import DetectedObject

__all__ = ["TagColours", "TagDetector", "TagCamera", "CameraError"]


class CameraError(RobotError):
    """The camera gives no frame, or the frame does not show the robot."""


@dataclass(frozen=True)
class TagColours:
    """Hue ranges (OpenCV's 0..180) of the tags, and the saturation/value a tag pixel needs."""

    head: tuple[int, int] = (20, 35)  # yellow
    body: tuple[int, int] = (45, 85)  # green
    target: tuple[tuple[int, int], ...] = ((0, 8), (170, 180))  # red wraps around
    obstacle: tuple[int, int] = (100, 130)  # blue
    min_saturation: int = 90
    min_value: int = 70


class TagDetector:
    """Finds the tags in RGB frames; ``homography`` maps pixels to floor metres."""

    def __init__(self, homography: np.ndarray, n_links: int, link_length: float, colours: TagColours | None = None,
                 min_area: int = 4, sensing_radius: float = 0.5):
        H = np.asarray(homography, dtype=float)
        if H.shape != (3, 3) or not np.all(np.isfinite(H)) or abs(np.linalg.det(H)) < 1e-12:
            raise ValueError("homography must be an invertible 3x3 matrix")
        self.H, self.n_links, self.link_length = H, n_links, link_length
        self.colours = colours or TagColours()
        self.min_area, self.sensing_radius = min_area, sensing_radius

    @classmethod
    def calibrate(cls, pixels: np.ndarray, floor: np.ndarray, **kwargs) -> TagDetector:
        """From four or more pixel positions of known floor points (metres)."""
        import cv2

        pixels, floor = np.asarray(pixels, dtype=np.float64), np.asarray(floor, dtype=np.float64)
        if pixels.shape != floor.shape or pixels.ndim != 2 or pixels.shape[1] != 2 or len(pixels) < 4:
            raise ValueError(f"calibration needs matching (n >= 4, 2) pixel and floor points, got {pixels.shape} and {floor.shape}")
        H, _ = cv2.findHomography(pixels, floor)
        if H is None:
            raise ValueError("calibration points are degenerate (three or more on a line?)")
        return cls(H, **kwargs)

    def to_floor(self, pixels: np.ndarray) -> np.ndarray:
        """Pixel ``(u, v)`` points ``[n, 2]`` on the floor, in metres."""
        p = np.column_stack([pixels, np.ones(len(pixels))]) @ self.H.T
        return p[:, :2] / p[:, 2:3]

    def _blobs(self, hsv: np.ndarray, ranges: tuple) -> list[tuple[np.ndarray, float]]:
        import cv2

        c = self.colours
        if isinstance(ranges[0], int):
            ranges = (ranges,)
        mask = np.zeros(hsv.shape[:2], dtype=np.uint8)
        for lo, hi in ranges:
            mask |= cv2.inRange(hsv, (lo, c.min_saturation, c.min_value), (hi, 255, 255))
        n, _, stats, centroids = cv2.connectedComponentsWithStats(mask)
        return [(centroids[k], float(stats[k, cv2.CC_STAT_AREA])) for k in range(1, n) if stats[k, cv2.CC_STAT_AREA] >= self.min_area]

    def _floor_area(self, centre: np.ndarray, area_px: float) -> float:
        """A blob's area on the floor (m^2), from the homography's local scale at its centre."""
        d = 0.5
        quad = self.to_floor(np.array([centre + (-d, -d), centre + (d, -d), centre + (d, d), centre + (-d, d)]))
        x, y = quad[:, 0], quad[:, 1]
        pixel_area = 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
        return area_px * pixel_area

    def detect_image(self, rgb: np.ndarray) -> tuple[np.ndarray | None, tuple[DetectedObject, ...]]:
        """``(link poses [n_links, 3] or None when the robot is not fully seen, objects)``."""
        import cv2

        if rgb.ndim != 3 or rgb.shape[2] != 3:
            raise CameraError(f"expected an RGB frame (h, w, 3), got shape {rgb.shape}")
        hsv = cv2.cvtColor(np.ascontiguousarray(rgb, dtype=np.uint8), cv2.COLOR_RGB2HSV)
        c = self.colours
        heads = self._blobs(hsv, c.head)
        bodies = self._blobs(hsv, c.body)
        poses = None
        if heads and len(bodies) >= self.n_links - 1:
            head = self.to_floor(np.array([max(heads, key=lambda b: b[1])[0]]))[0]
            body = self.to_floor(np.array([b[0] for b in bodies]))
            chain = [head]
            left = list(range(len(body)))
            for _ in range(self.n_links - 1):
                d = [np.linalg.norm(body[k] - chain[-1]) for k in left]
                j = int(np.argmin(d))
                if d[j] > 2.0 * self.link_length:
                    break
                chain.append(body[left.pop(j)])
            if len(chain) == self.n_links:
                xy = np.array(chain)
                ahead = np.vstack([2 * xy[0] - xy[1], xy[:-1]])  # the head points away from link 1
                behind = np.vstack([xy[1:], 2 * xy[-1] - xy[-2]])
                v = ahead - behind
                poses = np.column_stack([xy, np.arctan2(v[:, 1], v[:, 0])])
        objects = []
        for kind, ranges in (("target", c.target), ("obstacle", c.obstacle)):
            for k, (centre, area) in enumerate(self._blobs(hsv, ranges)):
                pos = self.to_floor(np.array([centre]))[0]
                radius = float(np.sqrt(self._floor_area(centre, area) / np.pi))
                near = ()
                if poses is not None:
                    gap = np.linalg.norm(poses[:, :2] - pos, axis=1) - radius
                    near = tuple(np.flatnonzero(gap <= self.sensing_radius).tolist())
                if kind == "target" or near:
                    objects.append(DetectedObject(kind, pos, radius, f"{kind}-{k}", near))
        return poses, tuple(objects)


class TagCamera:
    """Frames from OpenCV's capture (``source``: a device index or a video file) through a detector;
    ``detect()`` keeps the last full pose when a frame does not show every tag."""

    def __init__(self, source: int | str, detector: TagDetector):
        import cv2

        self.capture = cv2.VideoCapture(source)
        if not self.capture.isOpened():
            raise CameraError(f"camera {source!r} does not open (a wrong index or path, or no permission)")
        self.source, self.detector = source, detector
        self.last_poses: np.ndarray | None = None

    def frame(self) -> np.ndarray:
        import cv2

        ok, bgr = self.capture.read()
        if not ok:
            raise CameraError(f"camera {self.source!r} gives no frame")
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)

    def detect(self):
        poses, objects = self.detector.detect_image(self.frame())
        if poses is None:
            if self.last_poses is None:
                raise CameraError(f"camera {self.source!r}: the robot's tags are not all in view")
            poses = self.last_poses
        self.last_poses = poses
        return poses, objects

    def close(self) -> None:
        self.capture.release()
