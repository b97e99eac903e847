"""Output paths checked before anything is written: a one-line UserError instead of a
``FileExistsError``, ``NotADirectoryError`` or ``PermissionError`` half-way through a run."""

from __future__ import annotations

import tempfile
from pathlib import Path

from tawm_data.common.errors import UserError


def check_writable(path: Path, flag: str = "--out", folder: bool = True) -> None:
    """Refuse ``path`` if it is a file where a folder is needed (``folder``), if a file stands
    where one of its parent folders would be, or if that folder cannot be written.

    Writability is probed by creating (and removing) a temporary folder: ``os.access`` says yes
    to root and to read-only mounts alike, so it cannot tell."""
    path = Path(path)
    if folder and path.exists() and not path.is_dir():
        raise UserError(f"{flag} {path} is a file, not a folder: remove it or choose another {flag}")
    probe = path if path.is_dir() else path.parent
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise UserError(f"cannot write {path}: {probe} is a file, not a folder; choose another {flag}")
    try:
        tempfile.TemporaryDirectory(dir=probe, prefix=".tawm-write-probe-").cleanup()
    except OSError as err:
        raise UserError(f"cannot write under {probe} ({err.strerror or type(err).__name__}): "
                        f"choose a writable {flag}") from None
