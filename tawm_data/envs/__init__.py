"""Gymnasium environments for every Meta-World v3 task: ``tawm/<task>`` (docs/design.md's
protocol, any ``dt`` = k·``physics_dt``) and ``tawm-paper/<task>`` (the TAWM authors' stepping).

Gymnasium >= 1.0 has no plugin entry points, so the ids exist once this module is imported:
``gymnasium.make("tawm_data.envs:tawm/lever-pull-v3", dt=0.025)`` imports it.
"""

from __future__ import annotations

import gymnasium as gym

from tawm_data.recording.tasks import all_tasks

NAMESPACES = {"ours": "tawm", "tawm-paper": "tawm-paper"}
ENTRY_POINTS = {"ours": "tawm_data.envs.ours:TawmEnv", "tawm-paper": "tawm_data.envs.paper:PaperEnv"}


def env_id(task: str, protocol: str = "ours") -> str:
    """The registered id of ``task`` under ``protocol``, e.g. ``tawm/lever-pull-v3``."""
    return f"{NAMESPACES[protocol]}/{task}"


def register_all() -> None:
    """Register both ids of every Meta-World v3 task (idempotent)."""
    for task in all_tasks():
        for protocol, entry in ENTRY_POINTS.items():
            if env_id(task, protocol) not in gym.registry:
                gym.register(id=env_id(task, protocol), entry_point=entry, kwargs={"task": task})


register_all()
