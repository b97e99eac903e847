"""Headless rendering of a Meta-World scene with MuJoCo's own ``mujoco.Renderer``.

MuJoCo chooses its OpenGL backend from ``MUJOCO_GL`` when it is first imported (glfw by default,
which needs a display). :func:`default_gl_backend` runs before tawm imports MuJoCo: on a machine
without a display and without ``MUJOCO_GL`` set it picks EGL (Debian ``libegl1``) or else OSMesa
(``libosmesa6``), whichever library is installed; a value the user set is kept.
"""

from __future__ import annotations

import ctypes.util
import os
import sys
from typing import Any

import numpy as np

from tawm_data.common.errors import UserError

RENDER_MODES = ["rgb_array"]
DEFAULT_CAMERA, DEFAULT_SIZE = "corner2", (480, 480)
"""Meta-World's corner view of the table and arm; (height, width) in pixels."""
INSTALL_HINT = "install an OpenGL library (Debian: apt-get install libegl1, or libosmesa6 with MUJOCO_GL=osmesa)"


def default_gl_backend() -> str | None:
    """Set ``MUJOCO_GL`` to a headless backend when it is unset and there is no display; returns it."""
    if "MUJOCO_GL" in os.environ or not sys.platform.startswith("linux"):
        return os.environ.get("MUJOCO_GL")
    if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return None  # glfw works with a display
    for backend, library in (("egl", "EGL"), ("osmesa", "OSMesa")):
        if ctypes.util.find_library(library):
            os.environ["MUJOCO_GL"] = backend
            return backend
    return None


def check_render_mode(render_mode: str | None) -> str | None:
    """``render_mode`` if the envs have it (None: no rendering), else a one-line UserError."""
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise UserError(f"render_mode={render_mode!r} is not one this env has: use 'rgb_array' (MuJoCo's "
                        "offscreen renderer; gymnasium.wrappers.RecordVideo records it) or None")
    return render_mode


class SceneRenderer:
    """RGB frames of a Meta-World env's scene from one of its cameras, made on first use."""

    def __init__(self, model: Any, camera: str = DEFAULT_CAMERA, size: tuple[int, int] = DEFAULT_SIZE) -> None:
        import mujoco

        names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(model.ncam)]
        if camera not in names:
            raise UserError(f"camera {camera!r} is not in this task's scene: use one of {', '.join(names)}")
        height, width = size
        most = (model.vis.global_.offheight, model.vis.global_.offwidth)
        if not (0 < height <= most[0] and 0 < width <= most[1]):
            raise UserError(f"render size {height}x{width} (height x width) does not fit the scene's offscreen "
                            f"buffer: use at most {most[0]}x{most[1]}")
        self.model, self.camera, self.size = model, camera, (height, width)
        self._renderer: Any = None

    def render(self, data: Any) -> np.ndarray:
        """(height, width, 3) uint8 frame of ``data``'s current kinematics."""
        if self._renderer is None:
            import mujoco

            try:
                self._renderer = mujoco.Renderer(self.model, *self.size)
            except Exception as err:  # no usable OpenGL: say which backend was tried and what to do
                backend = os.environ.get("MUJOCO_GL", "glfw")
                raise UserError(f"rendering failed with MUJOCO_GL={backend} ({type(err).__name__}: "
                                f"{str(err).splitlines()[0] if str(err) else ''}): {INSTALL_HINT}; set "
                                "MUJOCO_GL before anything imports mujoco") from None
        self._renderer.update_scene(data, camera=self.camera)
        # Meta-World's corner cameras are rolled half a turn (its own render() shows the floor on top).
        return np.ascontiguousarray(self._renderer.render()[::-1, ::-1])

    def close(self) -> None:
        """Free the OpenGL context now (its finaliser fails at interpreter exit)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
