"""Physics backends: the MuJoCo simulation of a batch of scenes of one model.

The games never touch a per-scene ``MjData``: the engine (:mod:`torchrl_adv.envs.engine`)
reads and writes ``(nsim, …)`` arrays through this small interface, so that a backend may keep
its arrays anywhere (a GPU backend later):

* :meth:`~PhysicsBackend.bind`: live ``(nsim, …)`` arrays of MjData fields, refreshed after every
  call (``sensordata`` carries what the rules need of the contacts, through contact sensors):
  NumPy arrays, or torch tensors on the device where the backend keeps them (``"warp"``); the
  engine runs the rules in the namespace of these arrays (:mod:`torchrl_adv.envs.arrays`);
* :meth:`~PhysicsBackend.set_state`: put some scenes in given joint positions and velocities
  and compute their derived quantities (a reset);
* :meth:`~PhysicsBackend.step`: set every scene's controls and advance it ``nstep`` substeps;
* :meth:`~PhysicsBackend.set_model_field` / :meth:`~PhysicsBackend.model_field`: per-scene
  model values (the Sumo ring radius);
* :meth:`~PhysicsBackend.bad_state_counts`: how often MuJoCo met a bad state in each scene.

Two backends give the same numbers to the last bit (``tests/test_backends.py``):
``"loop"``, one ``MjData`` per scene stepped with ``mj_step``, and ``"batch"``,
``mujoco.batch.Batch`` stepping all scenes on a C thread pool. A third, ``"warp"``
(:mod:`torchrl_adv.envs.warp_backend`, the ``gpu`` extra), steps them as the worlds of one
MuJoCo Warp simulation on a GPU or Warp's CPU device, in float32 and without PGS.

The one place to add a backend: a :class:`PhysicsBackend` subclass and an entry in
:data:`BACKENDS`.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence

import mujoco
import numpy as np
from dm_control import mjcf
from mujoco import batch as mujoco_batch

from torchrl_adv.envs import checks

_BAD_STATE_WARNINGS = slice(int(mujoco.mjtWarning.mjWARN_BADQPOS),
                            int(mujoco.mjtWarning.mjWARN_BADQACC) + 1)
assert _BAD_STATE_WARNINGS.stop - _BAD_STATE_WARNINGS.start == 3  # BADQPOS, BADQVEL, BADQACC


class PhysicsBackend:
    """Many simulations of one compiled model, seen as ``(nsim, …)`` arrays."""

    name: str
    nsim: int
    scene: mjcf.Physics  # a compiled scene: where the MJCF elements are
    model: mujoco.MjModel  # the scenes' model (per-scene values: set_model_field)

    def bind(self, names: Sequence[str]) -> dict[str, np.ndarray]:
        """Live ``(nsim, …)`` arrays of the MjData fields ``names`` (read them, don't write)."""
        raise NotImplementedError

    def set_state(self, ids: np.ndarray, qpos: np.ndarray, qvel: np.ndarray) -> None:
        """Give the scenes ``ids`` (sorted) these joint positions and velocities (one row each)
        and compute their derived quantities (``mj_forward``); the rest of their state
        (controls, solver warm start, time) stays."""
        raise NotImplementedError

    def step(self, ctrl: np.ndarray, nstep: int) -> None:
        """Set every scene's controls (``nsim × nu``) and advance it ``nstep`` physics steps."""
        raise NotImplementedError

    def set_model_field(self, name: str, ids: np.ndarray, index, values) -> None:
        """Write ``values`` (one per scene of ``ids``) into ``model.<name>[index]`` of those
        scenes only."""
        raise NotImplementedError

    def model_field(self, name: str) -> np.ndarray:
        """``(nsim, …)`` values of a model field in each scene (read only)."""
        raise NotImplementedError

    def bad_state_counts(self) -> np.ndarray:
        """(nsim,) number of bad states (bad qpos, qvel or qacc; a MuJoCo error) met in each
        scene, an array of the bound fields' kind; MuJoCo resets such a scene silently inside
        a substep."""
        raise NotImplementedError


class LoopBackend(PhysicsBackend):
    """One ``MjData`` per scene, stepped one after the other with ``mj_step``.

    Args:
        physics: one compiled dm_control ``Physics`` per scene (each owns its model, so that
            per-scene model fields stay per scene); ``physics[i]`` is scene ``i`` itself.
    """

    name = "loop"

    def __init__(self, physics: Sequence[mjcf.Physics]):
        self.physics = list(physics)
        self.scene = self.physics[0]
        self.models = [p.model.ptr for p in self.physics]
        self.datas = [p.data.ptr for p in self.physics]
        self.model = self.models[0]
        self.nsim = len(self.physics)
        self._names: list[str] = []
        self._fields: dict[str, np.ndarray] = {}
        self._buffer = np.zeros((self.nsim, 0))
        self._sources: list[tuple[np.ndarray, ...]] = [() for _ in range(self.nsim)]

    def bind(self, names):
        new = [name for name in names if name not in self._fields]
        if new:
            self._names += new
            self._sources = [tuple(getattr(d, name).reshape(-1) for name in self._names)
                             for d in self.datas]
            self._buffer = np.zeros((self.nsim, sum(s.size for s in self._sources[0])))
            start = 0
            for name, source in zip(self._names, self._sources[0]):
                shape = getattr(self.datas[0], name).shape
                view = self._buffer[:, start:start + source.size].reshape(self.nsim, *shape)
                assert np.shares_memory(view, self._buffer)
                self._fields[name] = view
                start += source.size
            self.sync()
        return {name: self._fields[name] for name in names}

    def sync(self, ids=None) -> None:
        """Read the bound fields of the scenes ``ids`` (all by default) from their MjData: after
        each call, and after the physics was stepped outside the backend (composer's loop)."""
        for i in range(self.nsim) if ids is None else ids:
            np.concatenate(self._sources[i], out=self._buffer[i])

    def set_state(self, ids, qpos, qvel):
        for i, q, v in zip(ids, qpos, qvel):
            data = self.datas[i]
            data.qpos[:], data.qvel[:] = q, v
            mujoco.mj_forward(self.models[i], data)
        self.sync(ids)

    def step(self, ctrl, nstep):
        for model, data, c in zip(self.models, self.datas, ctrl):
            data.ctrl[:] = c
            mujoco.mj_step(model, data, nstep=nstep)
        self.sync()

    def set_model_field(self, name, ids, index, values):
        for i, value in zip(ids, values):
            getattr(self.models[i], name)[index] = value

    def model_field(self, name):
        return np.stack([getattr(m, name) for m in self.models])

    def bad_state_counts(self):
        return np.array([d.warning.number[_BAD_STATE_WARNINGS].sum() for d in self.datas],
                        dtype=np.int64)


class BatchBackend(PhysicsBackend):
    """All scenes in one ``mujoco.batch.Batch``, stepped on ``nthread`` C threads.

    Bit-identical to :class:`LoopBackend` at any thread count: the batch runs the same
    ``mj_step`` / ``mj_forward`` on each scene's state row.

    Args:
        scene: a compiled scene (the batch copies its model).
        nsim: number of scenes.
        nthread: threads including the caller's; 0 for all CPUs.
    """

    name = "batch"

    def __init__(self, scene: mjcf.Physics, nsim: int, nthread: int):
        self.scene, self.model, self.nsim = scene, scene.model.ptr, nsim
        self.batch = mujoco_batch.Batch(self.model, nsim, nthread)
        self._qpos, self._qvel = self.batch.bind("qpos"), self.batch.bind("qvel")
        self._ctrl = self.batch.bind("ctrl")
        self._errors = np.zeros(nsim, np.int64)
        self.batch.forward()

    def bind(self, names):
        return {name: self.batch.bind(name) for name in names}

    def _call(self, method, **kwargs) -> None:
        try:
            method(**kwargs)
        except mujoco_batch.SimulationError as error:  # those scenes kept their state
            self._errors[error.ids] += 1

    def set_state(self, ids, qpos, qvel):
        ids = np.asarray(ids, dtype=np.int32)
        self._qpos[ids], self._qvel[ids] = qpos, qvel
        self._call(self.batch.forward, ids=ids)

    def step(self, ctrl, nstep):
        self._ctrl[:] = ctrl
        self._call(self.batch.step, nstep=nstep)

    def set_model_field(self, name, ids, index, values):
        # Only the field itself changes (no set_const), as when editing one MjModel per scene.
        field = self.batch.expand(name)
        index = index if isinstance(index, tuple) else (index,)
        field[(np.asarray(ids),) + index] = values

    def model_field(self, name):
        values = self.batch.expanded(name)
        if values is None:
            return np.broadcast_to(getattr(self.model, name),
                                   (self.nsim, *getattr(self.model, name).shape))
        return values

    def bad_state_counts(self):
        return self.batch.warning[:, _BAD_STATE_WARNINGS, 1].sum(1) + self._errors


BACKENDS = ("batch", "loop", "warp")


def default_nthread() -> int:
    """Threads of the batch backend by default: two, or one on a one-CPU machine."""
    return min(2, os.cpu_count() or 1)


def make_backend(kind: str, compile_scene: Callable[[], mjcf.Physics], nsim: int,
                 nthread: int | None = None, warp_device: str | None = None) -> PhysicsBackend:
    """The backend ``kind`` for ``nsim`` scenes compiled by ``compile_scene``; ``nthread``
    threads for ``"batch"`` (default :func:`default_nthread`; 0: all CPUs); ``warp_device``
    for ``"warp"`` (``"cpu"``, ``"cuda:N"``; default a GPU where there is one)."""
    checks.choice("backend", kind, BACKENDS)
    if nthread is not None:
        nthread = checks.integer("nthread", nthread, 0,
                                 " (threads of the batch backend; 0: all CPUs)")
    if warp_device is not None and kind != "warp":
        raise ValueError(f"warp_device is an option of the warp backend, not of {kind!r}")
    if kind == "warp":
        if nthread not in (None, 1):
            raise ValueError(f"the warp backend has no threads: nthread must be 1 or None, "
                             f"got {nthread!r} (warp_device chooses where it runs)")
        from torchrl_adv.envs.warp_backend import WarpBackend  # the optional gpu extra

        return WarpBackend(compile_scene(), nsim, warp_device)
    if kind == "loop":
        if nthread not in (None, 1):
            raise ValueError(f"the loop backend steps on one thread: nthread must be 1 or "
                             f"None, got {nthread!r} (use backend='batch' for threads).")
        return LoopBackend([compile_scene() for _ in range(nsim)])
    return BatchBackend(compile_scene(), nsim, default_nthread() if nthread is None else nthread)
