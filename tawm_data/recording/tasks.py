"""Meta-World v3 tasks: names, env construction, episode layouts (``rand_vec``).

Meta-World ignores ``reset(seed=)``: we draw ``_last_rand_vec`` through its own sampler from our
seeded generator, store it, and rebuild it with ``_freeze_rand_vec = True`` and ``reset()``.
"""

from __future__ import annotations

import difflib
import warnings
from typing import Any

import mujoco
import numpy as np

from tawm_data.common.errors import UserError

PAPER_TASKS = (
    "assembly-v3",
    "basketball-v3",
    "box-close-v3",
    "faucet-open-v3",
    "hammer-v3",
    "handle-pull-v3",
    "lever-pull-v3",
    "pick-out-of-hole-v3",
    "sweep-into-v3",
)
"""The nine tasks of the TAWM paper (its Figure 2)."""

NATIVE_PHYSICS_DT = 0.0025
"""Meta-World's MuJoCo timestep (s); one native ``env.step`` is 5 of these (12.5 ms)."""

NATIVE_CONTROL_DT = 0.0125
"""Meta-World's native control period (s): the period its action scale is defined for."""

MIN_PHYSICS_DT, MAX_PHYSICS_DT = 0.0005, 0.0025


def all_tasks() -> list[str]:
    from metaworld.env_dict import ALL_V3_ENVIRONMENTS

    return list(ALL_V3_ENVIRONMENTS)


def check_task(name: str) -> str:
    """Return ``name`` if it is a Meta-World v3 task, else a UserError suggesting the nearest."""
    names = all_tasks()
    if name in names:
        return name
    if f"{name}-v3" in names:
        raise UserError(f"unknown task {name!r}: did you mean '{name}-v3'?")
    close = difflib.get_close_matches(name, names, n=3, cutoff=0.4)
    hint = f"did you mean {', '.join(repr(c) for c in close)}?" if close else "see metaworld.env_dict.ALL_V3_ENVIRONMENTS"
    raise UserError(f"unknown task {name!r}: {hint}")


def _patch_assembly(env: Any) -> None:
    # Meta-World 3.1.1's assembly calls a MuJoCo API that no longer exists; the peg's nut geom is
    # the object the reward's contact test is about.
    if type(env).__name__ == "SawyerNutAssemblyEnvV3":
        geom_id = mujoco.mj_name2id(env.model, mujoco.mjtObj.mjOBJ_GEOM, "WrenchHandle")
        if geom_id >= 0:
            env._get_id_main_object = lambda: geom_id


def _patch_contacts(env: Any) -> None:
    """Meta-World's ``touching_object`` on the contact arrays: the same forces summed in the same
    order, without a Python object per contact (docs/decisions.md)."""
    pads = [mujoco.mj_name2id(env.model, mujoco.mjtObj.mjOBJ_GEOM, n) for n in ("leftpad_geom", "rightpad_geom")]
    if min(pads) < 0:
        return

    def touching_object(object_geom_id: int) -> bool:
        contact = env.data.contact
        g1, g2 = contact.geom1, contact.geom2
        with_object = (g1 == object_geom_id) | (g2 == object_geom_id)
        forces = []
        for pad in pads:
            addresses = contact.efc_address[with_object & ((g1 == pad) | (g2 == pad))]
            forces.append(sum(env.data.efc_force[addresses].tolist()))  # Python's sum, as Meta-World's
        return 0 < forces[0] and 0 < forces[1]

    env.touching_object = touching_object


def make_env(task: str) -> Any:
    """A Meta-World env for ``task`` with the goal observable (as MT1 sets it)."""
    from metaworld.env_dict import ALL_V3_ENVIRONMENTS

    check_task(task)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = ALL_V3_ENVIRONMENTS[task]()
    env._set_task_called = True
    env._partially_observable = False
    # Meta-World caches the goal-hiding observation space at construction; set_task drops it when
    # observability changes, so do the same (else env.step zeroes the goal in its observations).
    env.__dict__.pop("sawyer_observation_space", None)
    env._set_task_inner()
    _patch_assembly(env)
    _patch_contacts(env)
    return env


def draw_layout(env: Any, rng: np.random.Generator) -> np.ndarray:
    """Draw a new episode layout with Meta-World's own sampler, seeded by ``rng``; reset to it."""
    env._freeze_rand_vec = False
    env.seeded_rand_vec = True
    env.np_random = np.random.Generator(np.random.PCG64(int(rng.integers(2**63))))
    reset_native(env)
    layout = np.array(env._last_rand_vec, dtype=np.float64)
    # Meta-World's reset runs reset_model twice, and unfrozen each run draws a new vector, so
    # the state left now is not the one the stored layout rebuilds: reset again, frozen.
    env._freeze_rand_vec = True
    reset_native(env)
    return layout


def reset_native(env: Any) -> None:
    """``env.reset()`` at Meta-World's native timestep, from cleared ``mjData``, so the initial
    state (and ``init_tcp``, which rewards read) depends on the layout alone, not on past episodes."""
    env.model.opt.timestep = NATIVE_PHYSICS_DT
    mujoco.mj_resetData(env.model, env.data)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env.reset()


def reset_to_layout(env: Any, layout: np.ndarray, physics_dt: float) -> None:
    """Rebuild an episode's layout, then switch to physics step ``physics_dt`` at time 0."""
    env._freeze_rand_vec = True
    env._last_rand_vec = np.array(layout, dtype=np.float64)
    reset_native(env)
    start_episode(env, physics_dt)


def start_episode(env: Any, physics_dt: float) -> None:
    env.model.opt.timestep = physics_dt
    env.data.time = 0.0
    for w in env.data.warning:
        w.number = 0
