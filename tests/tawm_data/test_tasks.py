"""Env construction: the patches make_env applies keep Meta-World's answers."""

import mujoco
import pytest

from tawm_data.recording import physics
from tawm_data.recording.frames import frame_spec
from tawm_data.recording.recorder import Recorder
from tawm_data.recording.tasks import make_env


@pytest.mark.parametrize("task", ["sweep-into-v3", "pick-place-v3"])
def test_fast_contact_test_equals_metaworlds(task):
    """At every row of an expert episode (pads off and on the object) the array-based
    ``touching_object`` answers as Meta-World's own loop over contact objects."""
    env = make_env(task)
    episode = Recorder(task, 0.0025, env, frame_spec(env)).record(0, "expert", 2.0, "aligned", 0.05, label=False)
    object_id, metaworlds = env._get_id_main_object(), type(env).touching_object
    ours, theirs = [], []
    for state in episode.sim_state:
        physics.set_state(env, state)
        mujoco.mj_forward(env.model, env.data)
        ours.append(env.touching_object(object_id))
        theirs.append(metaworlds(env, object_id))
    assert ours == theirs
    assert 0 < sum(ours) < len(ours), "the episode must hold rows touching and not touching"
    # another geom id than the object's: contacts with other geoms are not counted
    assert env.touching_object(-1) is False and metaworlds(env, -1) is False

