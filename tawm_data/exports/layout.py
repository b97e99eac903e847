"""What a row of an export is, how its episodes are cut, what to split on (``--shape``).

``transitions`` (d4rl): a row per exact transition at Δt; ``chains``: every maximal chain
(:mod:`tawm_data.resampling.chains`) an episode; ``episodes``: only the recorded episodes whole at
Δt. In d4rl's chains/episodes files an episode's last row holds its final observation, so an
episode-based loader gets all L transitions. Written into every export's attributes.
"""

from __future__ import annotations

from tawm_data.resampling.chains import EPISODE_CUT

SHAPES = ("transitions", "chains", "episodes")
DEFAULT_SHAPE = {"d4rl": "transitions", "minari": "chains"}

OBSERVATION_LAYOUT = (
    "39-D, float32 copies of the env's float64 values (tawm_data.envs, Meta-World's order): "
    "[0:18] the frame at this instant: [0:3] hand xyz (m), [3] gripper opening (claw distance / 0.1, "
    "in [0, 1]), [4:7] object 1 position, [7:11] object 1 quaternion, [11:14] object 2 position, "
    "[14:18] object 2 quaternion (zeros where the task has no second object; quaternion order as "
    "the task reports it); [18:36] the frame one control period dt earlier (the episode's first "
    "frame until dt has elapsed); [36:39] the goal position"
)
SPLIT_ON = (
    "infos/episode (the recorded episode): chains of one recorded episode overlap in time (phases "
    "i mod k), so splitting by exported episode or by row leaks near-duplicates between train and test"
)

ROW = {
    "transitions": ("one exact transition (s, a, r, s') at dt: observations[i] -> next_observations[i] "
                    "under actions[i] held for dt; rewards/infos/success are Meta-World's at s'"),
    "chains": ("one observation of an exported episode (a maximal chain of exact dt-steps); row i -> i+1 "
               "is a transition under actions[i] with rewards[i] unless timeouts[i] (the episode's "
               "final observation; its action and reward are zero placeholders)"),
    "episodes": ("one observation of an exported episode (a whole recorded episode at dt, from its "
                 "reset); row i -> i+1 is a transition under actions[i] with rewards[i] unless "
                 "timeouts[i] (the final observation; zero placeholders)"),
}
MINARI_STEP = ("each Minari episode is one chain (or one whole recorded episode with --shape episodes): "
               "L+1 observations, L actions and rewards; infos success/episode/row per observation")
_EPISODE_LOADERS = ("d3rlpy: MDPDataset(observations, actions, rewards, terminals, timeouts, "
                    "action_space=ActionSpace.CONTINUOUS, action_size=4) (name the space: d3rlpy guesses it "
                    "from the first episode, which a saturated expert makes look discrete); D4RL: qlearning_dataset")
LOADERS = {
    "transitions": ("D4RL-style users: the file's observations/actions/rewards/next_observations/terminals "
                    "are qlearning_dataset's output already (calling qlearning_dataset pairs row i with "
                    "row i+1 and drops each chain's last transition). d3rlpy: interleave each row with "
                    "its next observation into 2-observation episodes, action_space=ActionSpace.CONTINUOUS "
                    "(README: 'Loading exports')"),
    "chains": _EPISODE_LOADERS,
    "episodes": _EPISODE_LOADERS,
}


def describe(shape: str, fmt: str) -> dict[str, str]:
    """The attributes that say what an export of ``shape`` in format ``fmt`` holds."""
    return {"shape": shape, "row": MINARI_STEP if fmt == "minari" else ROW[shape],
            "episode_cut": EPISODE_CUT if shape != "episodes" else "whole recorded episodes at dt (chains from reset to end)",
            "observation_layout": OBSERVATION_LAYOUT, "split_on": SPLIT_ON,
            "loader": "minari.load_dataset(id); recover_environment() is the env at this dt" if fmt == "minari" else LOADERS[shape]}
