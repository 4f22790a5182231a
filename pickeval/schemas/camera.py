"""The pinhole camera of a scene: focal lengths and principal point in pixels, image size."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics as ``sensor_msgs/CameraInfo`` gives them (``K``), with the image size.

    The one camera model of pickeval: the cell configures it, ingest records it per scene, the
    features back-project with it.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def matrix(self) -> tuple[float, ...]:
        """``K`` row by row, as CameraInfo carries it."""
        return (self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0)
