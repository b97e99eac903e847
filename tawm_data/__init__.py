"""tawm_data: high-rate Meta-World recordings, exact any-Δt resampling, exports."""

from tawm_data.common.rendering import default_gl_backend

# MuJoCo picks its OpenGL backend once, when it is first imported: choose a headless one first.
default_gl_backend()

from tawm_data.common.errors import UserError  # noqa: E402
from tawm_data.storage.store import Store  # noqa: E402

__all__ = ["Store", "UserError"]
