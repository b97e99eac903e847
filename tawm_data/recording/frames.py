"""Meta-World's 18-D frame as index gathers, set up once per task.

The recorder copies only the simulator rows a frame is made of and assembles a whole episode's
frames at once; which rows is found per task by matching Meta-World's own frame block by block at
random states. :func:`frame_spec` returns ``None`` unless the match is exact at every probe and a
recheck, and the recorder then calls Meta-World's function per row.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from tawm_data.common.observation import FRAME_DIM
from tawm_data.recording.tasks import draw_layout

N_PROBES = 8
POS_SOURCES = ("xpos", "site_xpos", "geom_xpos")
QUAT_SOURCES = ("xquat", "geom_xmat", "site_xmat")
WIDTH = {"xpos": 3, "site_xpos": 3, "geom_xpos": 3, "xquat": 4, "geom_xmat": 9, "site_xmat": 9}
# Object blocks of the frame after hand (0-2) and gripper (3): pos, quat, pos, quat.
BLOCKS = ((4, 3), (7, 4), (11, 3), (14, 4))


def _as_quat(source: str, block: np.ndarray) -> np.ndarray:
    # Tasks that report a geom's or site's orientation do so via scipy (x, y, z, w order).
    if source.endswith("xmat"):
        return matrix_to_quat(block.reshape(-1, 3, 3)).reshape(*block.shape[:-1], 4)
    return block


_EYE = np.eye(3)


def matrix_to_quat(matrices: np.ndarray) -> np.ndarray:
    """``Rotation.from_matrix(matrices).as_quat()``, bit for bit: matrices that pass scipy's
    orthogonality test, tightened, go through ``assume_valid``; others take scipy's full path."""
    gram = matrices @ matrices.transpose(0, 2, 1)
    if np.abs(gram - _EYE).max(initial=0.0) <= 1e-12 and (np.linalg.det(matrices) > 0).all():
        return Rotation.from_matrix(matrices, assume_valid=True).as_quat()
    return Rotation.from_matrix(matrices).as_quat()


@dataclass(frozen=True)
class FrameSpec:
    """Where each object block of the frame comes from.

    ``blocks[b]`` is ``(source, row, offsets)`` with frame[block] = value(source[row]) + offsets,
    or ``("zeros", -1, ())``. Dimensions 0-2 are the hand's position and 3 the gripper opening
    (distance of the two claws / 0.1, clipped to [0, 1]) for every task.
    """

    hand: int
    claws: tuple[int, int]
    blocks: tuple[tuple[str, int, tuple[float, ...]], ...]

    def rows(self) -> dict[str, np.ndarray]:
        rows: dict[str, set[int]] = {"xpos": {self.hand, *self.claws}}
        for source, row, _ in self.blocks:
            if source != "zeros":
                rows.setdefault(source, set()).add(row)
        return {s: np.array(sorted(r), dtype=np.int64) for s, r in rows.items()}


class FrameGatherer:
    """Copies the rows a frame needs out of ``mjData`` each step; assembles frames afterwards."""

    def __init__(self, spec: FrameSpec, capacity: int, extra: dict[str, list[int]] | None = None) -> None:
        """``extra``: more rows to copy each step (e.g. :func:`tawm_data.recording.batch_labels.label_rows`)."""
        self.spec = spec
        self.rows = spec.rows()
        for source, ids in (extra or {}).items():
            self.rows[source] = np.union1d(self.rows.get(source, np.array([], np.int64)), ids).astype(np.int64)
        self.bufs = {s: np.empty((capacity, len(r), WIDTH[s])) for s, r in self.rows.items()}
        self._gathers = [(name, self.rows[name], buf) for name, buf in self.bufs.items()]
        self._index = {s: {int(r): i for i, r in enumerate(rows)} for s, rows in self.rows.items()}

    def gather(self, data: Any, t: int) -> None:
        """Copy the rows of the kinematics now in ``data`` into slot ``t``."""
        if data is not getattr(self, "_bound", None):
            # mjData's array attributes are fixed buffers: take the views once, not per step.
            self._bound = data
            self._views = [(getattr(data, name), rows, buf) for name, rows, buf in self._gathers]
        for view, rows, buf in self._views:
            view.take(rows, 0, buf[t])  # the method: np.take's Python wrapper costs as much as the copy

    def copies(self, rows: dict[str, list[int]]) -> bool:
        """Whether every one of ``rows`` is copied each step."""
        return all(int(i) in self._index.get(s, {}) for s, ids in rows.items() for i in ids)

    def gathered(self, source: str, ids: list[int], n: int) -> np.ndarray:
        """The copied rows ``ids`` of ``source`` in slots ``0..n-1``: (n, len(ids), width)."""
        return self.bufs[source][:n][:, [self._index[source][int(i)] for i in ids]]

    def frames(self, n: int) -> np.ndarray:
        """The float64 frames of slots ``0..n-1``, with Meta-World's arithmetic."""
        return self._assemble({s: b[:n] for s, b in self.bufs.items()})

    def frames_at(self, slots: list[int]) -> np.ndarray:
        """The frames of a few slots (a policy's observation at a hold boundary)."""
        return self._assemble({s: b[slots] for s, b in self.bufs.items()})

    def _assemble(self, bufs: dict[str, np.ndarray]) -> np.ndarray:
        spec = self.spec
        n = len(bufs["xpos"])
        out = np.zeros((n, FRAME_DIM))
        index = self._index
        xpos = bufs["xpos"]
        out[:, 0:3] = xpos[:, index["xpos"][spec.hand]]
        diff = xpos[:, index["xpos"][spec.claws[0]]] - xpos[:, index["xpos"][spec.claws[1]]]
        # The same reduction as Meta-World's np.linalg.norm of a 1-D vector (a dot product).
        out[:, 3] = np.clip(np.sqrt(np.array([v.dot(v) for v in diff])) / 0.1, 0.0, 1.0)
        for (start, width), (source, row, offsets) in zip(BLOCKS, spec.blocks, strict=True):
            if source == "zeros":
                continue
            value = _as_quat(source, bufs[source][:, index[source][row]])
            out[:, start : start + width] = value + np.array(offsets) if any(offsets) else value
        return out


def _probe(env: Any, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """A random layout and a random joint configuration around its initial one."""
    model, data = env.model, env.data
    draw_layout(env, rng)
    data.qpos[:] = data.qpos + rng.normal(0.0, 0.05, size=model.nq)
    mujoco.mj_normalizeQuat(model, data.qpos)
    mujoco.mj_kinematics(model, data)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        frame = np.array(env._get_curr_obs_combined_no_goal(), dtype=np.float64)
    raw = {s: np.array(getattr(data, s)) for s in WIDTH}
    return {"frame": frame, "raw": raw}


def _match_block(start: int, width: int, probes: list[dict]) -> tuple[str, int, tuple[float, ...]] | None:
    values = np.stack([p["frame"][start : start + width] for p in probes])  # (probe, width)
    if not values.any():
        return ("zeros", -1, ())
    sources = POS_SOURCES if width == 3 else QUAT_SOURCES
    cands = {s: _as_quat(s, np.stack([p["raw"][s] for p in probes])) for s in sources}
    for source, cand in cands.items():  # (probe, row, width)
        exact = np.all(cand == values[:, None, :], axis=(0, 2))
        if exact.any():
            return (source, int(np.flatnonzero(exact)[0]), (0.0,) * width)
    # A constant offset (faucet-open reports a site 1 cm lower); positions only.
    for source, cand in cands.items() if width == 3 else ():
        offsets = np.round(values[:, None, :] - cand, 9)
        steady = np.all(offsets == offsets[0], axis=0).all(axis=1)
        for row in np.flatnonzero(steady):
            off = offsets[0, row]
            if np.all(cand[:, row] + off == values):
                return (source, int(row), tuple(float(o) for o in off))
    return None


def frame_spec(env: Any, seed: int = 0) -> FrameSpec | None:
    """Discover the task's frame gathers, or ``None`` if any block has no exact source.

    Leaves the env at a probe state: reset it afterwards.
    """
    model = env.model
    body = lambda name: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)  # noqa: E731
    rng = np.random.default_rng(seed)
    probes = [_probe(env, rng) for _ in range(N_PROBES)]
    blocks = []
    for start, width in BLOCKS:
        match = _match_block(start, width, probes)
        if match is None:
            return None
        blocks.append(match)
    spec = FrameSpec(hand=body("hand"), claws=(body("rightclaw"), body("leftclaw")), blocks=tuple(blocks))
    gatherer = FrameGatherer(spec, 1)
    for _ in range(N_PROBES):
        check = _probe(env, rng)
        gatherer.gather(_RawData(check["raw"]), 0)
        if not np.array_equal(gatherer.frames(1)[0], check["frame"]):
            return None
    return spec


class _RawData:
    """An ``mjData``-like view of a probe's copied arrays."""

    def __init__(self, raw: dict[str, np.ndarray]) -> None:
        self.__dict__.update(raw)
