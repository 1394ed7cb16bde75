"""Off-screen frames of the MyoSuite model: a strip of side views over a walk, saved as one PNG.

MuJoCo renders without a display through OSMesa (Debian's ``libosmesa6``,
installed by ``make myosuite``) or EGL; ``MUJOCO_GL`` chooses, OSMesa by
default here.  It must be set before MuJoCo creates its first GL context.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from kneetune.report.atomic import write_atomic


def use_offscreen_gl() -> str:
    """Select an off-screen GL backend for MuJoCo (``MUJOCO_GL``, default ``osmesa``); returns it."""
    backend = os.environ.setdefault("MUJOCO_GL", "osmesa")
    if backend == "osmesa":
        os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
    elif backend == "egl":
        os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    return backend


class SideCamera:
    """Renders the model from its right side, following the pelvis."""

    def __init__(self, model: Any, *, width: int = 320, height: int = 400, distance_m: float = 2.6) -> None:
        use_offscreen_gl()
        import mujoco

        self._mj = mujoco
        self._renderer = mujoco.Renderer(model, height=height, width=width)
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        self._cam.azimuth = 90.0  # looking along +y: the model walks to the right of the image
        self._cam.elevation = -8.0
        self._cam.distance = distance_m
        self._root = int(model.body("root").id)

    def frame(self, data: Any) -> NDArray[np.uint8]:
        self._cam.lookat[:] = [float(data.xpos[self._root][0]), 0.0, 0.75]
        self._renderer.update_scene(data, camera=self._cam)
        return np.asarray(self._renderer.render(), dtype=np.uint8).copy()

    def close(self) -> None:
        self._renderer.close()


def save_strip(frames: list[NDArray[np.uint8]], path: str | Path) -> Path:
    """Frames side by side in one PNG, written atomically."""
    if not frames:
        raise ValueError("no frames to save")
    from PIL import Image

    strip = np.concatenate(frames, axis=1)
    return write_atomic(path, lambda tmp: Image.fromarray(strip).save(tmp, format="PNG"))


def render_walk(sim: Any, impedance: Any, path: str | Path, *, frames: int = 8, cycles: int = 1) -> Path:
    """A strip of ``frames`` side views evenly spaced over ``cycles`` gait cycles of ``sim`` (a
    :class:`~kneetune.sim.myosuite_sim.MyoSuiteSimulator`) from its nominal heel strike at ``impedance``."""
    if not 1 <= frames <= 40:
        raise ValueError(f"frames = {frames} must be in [1, 40]")
    walker = sim.walker
    start = sim.nominal_heel_strike()
    if isinstance(start, str):
        raise ValueError(start)
    cam = SideCamera(walker.model)
    period = walker.gait.period_s * cycles
    t0 = start.time_s
    times = [t0 + period * (k + 0.5) / frames for k in range(frames)]
    shots: list[NDArray[np.uint8]] = []

    def on_step(data: Any) -> None:
        if len(shots) < len(times) and float(data.time) >= times[len(shots)]:
            shots.append(cam.frame(data))

    try:
        walker.run(impedance, cycles=cycles, start=start, on_step=on_step)
    finally:
        cam.close()
    if not shots:
        raise ValueError("the walk ended before the first frame")
    return save_strip(shots, path)
