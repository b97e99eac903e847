"""Device selection: "auto" is CUDA when present, else the CPU (docs/design.md §6)."""

from __future__ import annotations

import re

import torch

from tawm_data.common.errors import UserError

_DEVICE_RE = re.compile(r"^(auto|cpu|cuda(:\d+)?)$")


def resolve_device(name: str = "auto") -> torch.device:
    """``auto`` -> ``cuda`` if available else ``cpu``; ``cpu``/``cuda``/``cuda:N`` as given."""
    if not _DEVICE_RE.match(name):
        raise UserError(f"unknown device {name!r}: use auto, cpu, cuda or cuda:N")
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name.startswith("cuda"):
        if not torch.cuda.is_available():
            raise UserError(f"device {name} asked for but this torch build sees no CUDA GPU; use --device cpu or auto")
        index = int(name.split(":")[1]) if ":" in name else 0
        if index >= torch.cuda.device_count():
            raise UserError(f"device {name} does not exist ({torch.cuda.device_count()} CUDA device(s)); use cuda:0")
    return torch.device(name)
