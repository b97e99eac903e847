"""Gymnasium environments for every Meta-World v3 task under either protocol.

- ``tawm/<task>`` (:class:`tawm_data.envs.ours.TawmEnv`): docs/design.md's protocol, any
  control period ``dt`` = k·``physics_dt`` (seconds), episodes of ``duration`` seconds.
- ``tawm-paper/<task>`` (:class:`tawm_data.envs.paper.PaperEnv`): the TAWM authors' stepping of
  Meta-World's ``env.step`` at the paper's ``paper_dt``.

Gymnasium >= 1.0 has no plugin entry points (its ``gymnasium.envs`` hook was removed), so the ids
exist once this module is imported: ``gymnasium.make("tawm_data.envs:tawm/lever-pull-v3",
dt=0.025, physics_dt=0.0005)`` imports it (Gymnasium's ``module:id`` form), as does
``import tawm_data.envs``; an env spec from here (a Minari dataset's) names its entry point by
path, so ``gymnasium.make(spec)`` needs no import at all.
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
