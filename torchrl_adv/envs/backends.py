"""Physics backends: the MuJoCo simulation of a batch of scenes of one model.

The games never touch a per-scene ``MjData``: the engine (:mod:`torchrl_adv.envs.engine`)
reads and writes ``(nsim, …)`` arrays through this small interface, so that a backend may keep
its arrays anywhere (a GPU backend later):

* :meth:`~PhysicsBackend.bind`: live ``(nsim, …)`` arrays of MjData fields, refreshed after every
  call;
* :meth:`~PhysicsBackend.set_state`: put some scenes in given joint positions and velocities
  and compute their derived quantities (a reset);
* :meth:`~PhysicsBackend.step`: set every scene's controls and advance it ``nstep`` substeps;
* :meth:`~PhysicsBackend.set_model_field`: a per-scene model value (the Sumo ring radius);
* :meth:`~PhysicsBackend.bad_state_counts`: how often MuJoCo met a bad state in each scene.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np
from dm_control import mjcf

from torchrl_adv.envs import fidelity

_BAD_STATE_WARNINGS = slice(int(mujoco.mjtWarning.mjWARN_BADQPOS),
                            int(mujoco.mjtWarning.mjWARN_BADQACC) + 1)
assert _BAD_STATE_WARNINGS.stop - _BAD_STATE_WARNINGS.start == 3  # BADQPOS, BADQVEL, BADQACC


class PhysicsBackend:
    """Many simulations of one compiled model, seen as ``(nsim, …)`` arrays."""

    name: str
    nsim: int
    model: mujoco.MjModel

    def bind(self, names: Sequence[str]) -> dict[str, np.ndarray]:
        """Live ``(nsim, …)`` arrays of the MjData fields ``names`` (read them, don't write)."""
        raise NotImplementedError

    def set_state(self, ids: np.ndarray, qpos: np.ndarray, qvel: np.ndarray) -> None:
        """Give the scenes ``ids`` these joint positions and velocities (one row each) and
        compute their derived quantities (``mj_forward``)."""
        raise NotImplementedError

    def step(self, ctrl: np.ndarray, nstep: int) -> None:
        """Set every scene's controls (``nsim × nu``) and advance it ``nstep`` physics steps."""
        raise NotImplementedError

    def set_model_field(self, name: str, ids: np.ndarray, index, values) -> None:
        """Write ``values`` (one per scene of ``ids``) into ``model.<name>[index]`` of those
        scenes only."""
        raise NotImplementedError

    def bad_state_counts(self) -> np.ndarray:
        """(nsim,) number of bad states (bad qpos, qvel or qacc) MuJoCo met in each scene; it
        resets such a scene silently inside a substep."""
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
            model, data = self.models[i], self.datas[i]
            data.qpos[:], data.qvel[:] = q, v
            mujoco.mj_forward(model, data)
            fidelity.update_contact_forces(model, data)
        self.sync(ids)

    def step(self, ctrl, nstep):
        for model, data, c in zip(self.models, self.datas, ctrl):
            data.ctrl[:] = c
            mujoco.mj_step(model, data, nstep=nstep)
            fidelity.update_contact_forces(model, data)
        self.sync()

    def set_model_field(self, name, ids, index, values):
        for i, value in zip(ids, values):
            getattr(self.models[i], name)[index] = value

    def bad_state_counts(self):
        return np.array([d.warning.number[_BAD_STATE_WARNINGS].sum() for d in self.datas],
                        dtype=np.int64)

    def contacts(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Geom pairs (ncon × 2) and penetration distances of scene ``i``'s contacts."""
        data = self.datas[i]
        return data.contact.geom[:data.ncon], data.contact.dist[:data.ncon]
