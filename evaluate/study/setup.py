"""What drives the numbers, read from the profile (never hard-coded): the store, the training
recipe, how controller checkpoints are selected, the planner, the success metric; and what each
ablation variant changes from the authors' configuration."""

from __future__ import annotations

import dataclasses

from evaluate.study.profiles import Profile, Variant


def arg(args: tuple[str, ...], flag: str, default=None):
    """The value after the last ``flag`` in ``args`` (``True`` for a flag without one)."""
    if flag not in args:
        return default
    i = len(args) - 1 - args[::-1].index(flag)
    return args[i + 1] if i + 1 < len(args) and not args[i + 1].startswith("--") else True


def values(args: tuple[str, ...], flag: str) -> list[str]:
    """Every value after the first ``flag`` in ``args``, up to the next flag."""
    if flag not in args:
        return []
    i = args.index(flag) + 1
    out = []
    while i < len(args) and not args[i].startswith("--"):
        out.append(args[i])
        i += 1
    return out


def grid(args: tuple[str, ...]) -> list[str]:
    """The values of ``--dt-grid`` in ``args``."""
    return values(args, "--dt-grid")


def curve_period_ms(profile: Profile) -> float:
    """The control period (ms) the learning curves' closed loop runs at: its first ``--dt-grid``
    value, else the profile's reference period."""
    from tawm_data.common.units import parse_time

    periods = grid(profile.curve_closed_loop_args)
    return 1000 * parse_time(periods[0]) if periods else profile.reference_dt_ms


def _flags(args: tuple[str, ...], flags: list[str]) -> str:
    return ", ".join(f"`{' '.join([f, *values(args, f)])}`" for f in flags)


def planner(args: tuple[str, ...]) -> str:
    """MPPI's settings as a phrase: the profile's closed-loop arguments over MPPIConfig's defaults."""
    from tawm_models.planner import MPPIConfig

    d = MPPIConfig()
    it, ns = arg(args, "--mppi.iterations", d.iterations), arg(args, "--mppi.num-samples", d.num_samples)
    el, pi = arg(args, "--mppi.num-elites", d.num_elites), arg(args, "--mppi.num-pi-trajs", d.num_pi_trajs)
    coef = arg(args, "--mppi.prior-coef", d.prior_coef)
    mean = "--mppi.prior-mean-traj" in args or (d.prior_mean_traj and "--mppi.no-prior-mean-traj" not in args)
    return (f"MPPI, {it} iterations × {ns} samples, {el} elites, {pi} samples from the policy prior, prior "
            f"coefficient {float(coef):g}" + (", the prior's mean plan always a candidate" if mean else ""))


def _selection(profile: Profile) -> str:
    from evaluate.closed_loop.select import SelectConfig

    if not profile.select_args:
        return "**Controller checkpoint**: the last one (no selection)."
    d = dataclasses.fields(SelectConfig)
    default = {f.name: f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default for f in d}
    a = profile.select_args
    seeds = arg(a, "--seeds", ",".join(map(str, default["seeds"])))
    periods = grid(a) or default["dt_grid"]
    every = arg(profile.train_args, "--checkpoint-every", "?")
    return (f"**Controller checkpoint**: of the checkpoints saved every {every} updates, the one whose policy prior "
            f"succeeds most often when run in the simulator on validation seed {seeds} "
            f"({arg(a, '--episodes', default['episodes'])} episodes at each of {', '.join(periods)}): offline "
            "training, online selection. Question 1 and 2 use it; question 3's curves score every checkpoint.")


def lines(profile: Profile) -> list[str]:
    """The first screen's five setup lines."""
    from tawm_models.config import LearnerConfig

    ours = profile.closed_loop_args.get("ours", ())
    bc = arg(profile.train_args, "--learner.bc-coef", f"{LearnerConfig().bc_coef:g}")
    length = arg(ours, "--episode-length", "the closed loop's default")
    decisions = arg(ours, "--decisions")
    span = f"max({decisions} decisions, {length})" if decisions else length
    episodes, seeds = arg(ours, "--episodes", "?"), arg(ours, "--seeds", "?")
    return [
        f"- **Data**: offline stores recorded once per task (the paper's behaviour mix; no model ever collects), `python -m tawm_data.collect "
        f"{' '.join(profile.collect_args)}` on {', '.join(profile.tasks)}"
        + (f"; further stores: {', '.join(profile.stores)}" if profile.stores else "") + ".",
        f"- **Training**: {arg(profile.train_args, '--updates', '?')} updates of {arg(profile.train_args, '--batch-size', '?')} "
        f"sequences, training seeds {', '.join(map(str, profile.seeds))}; behaviour-cloning weight {bc} "
        "(`--learner.bc-coef`) unless a variant sets its own.",
        f"- {_selection(profile)}",
        f"- **Planner**: {planner(ours)}, for every model unless a variant sets its own.",
        f"- **Success**: the task solved at any step of an episode lasting {span} ({episodes} episodes on evaluation "
        f"seed {seeds} per training seed); the paper reads success at the last of 100 agent steps, shown beside "
        "their logs.",
    ]


def ablations(profile: Profile) -> list[Variant]:
    """The variants trained on fewer seeds than the profile's, besides the store-size curve's: one
    change at a time from the authors' configuration (empty for a profile without them)."""
    return [v for v in profile.variants if v.seeds and not v.subset_of]


def difference(v: Variant, ref: Variant, profile: Profile) -> str:
    """What ``v`` changes from ``ref``, in words, from their fields."""
    if v.name == ref.name:
        return "the authors' configuration as their code runs it (TD-MPC2's planner, no behaviour cloning)"
    by_name = {x.name: x for x in profile.variants}
    model = by_name.get(v.model_from) if v.model_from else v
    parts = []
    if v.model_from:
        parts.append(f"plans with {v.model_from}'s trained model")
    if model is not None and model is not ref:
        gone = [a for a in ref.train_args if a not in model.train_args and a.startswith("--")]
        new = [a for a in model.train_args if a not in ref.train_args and a.startswith("--")]
        if gone:
            parts.append("training without " + _flags(ref.train_args, gone))
        if new:
            parts.append("training with " + _flags(model.train_args, new))
        if model.store != ref.store:
            parts.append(f"trained on the {model.store} store")
    if v.ours_args != ref.ours_args:
        parts.append(f"planner: {planner((*profile.closed_loop_args.get('ours', ()), *v.ours_args))}")
    return "; ".join(parts) or "no difference in its arguments"
