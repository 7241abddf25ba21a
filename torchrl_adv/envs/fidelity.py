"""The physics fidelity fixes that make modern MuJoCo play like the one the zoo was trained on.

Both fixes of the games spec live here and nowhere else:

1. **Legacy capsule inertia** (:func:`apply_legacy_capsule_inertia`). MuJoCo before 2.1.2 gave a
   capsule the mass and inertia of a solid cylinder spanning its segment extended by r/2 at each
   end (no hemispheres). We let MuJoCo itself compute each body's inertia from such cylinders and
   write the result into the body as an explicit ``<inertial>``: the model keeps its capsules for
   collisions and rendering, and carries the legacy masses (humanoid 39.65 kg, ant 0.879 kg).
2. **Contact forces** (:func:`update_contact_forces`). Modern MuJoCo fills ``cfrc_ext`` only in
   ``mj_rnePostConstraint``; the games call it after every step and every reset, before building
   observations.
"""

from __future__ import annotations

import functools

import mujoco
import numpy as np
from dm_control import mjcf


def legacy_capsule_cylinder(fromto: np.ndarray, radius: float) -> np.ndarray:
    """The ``fromto`` of the solid cylinder that legacy MuJoCo used for a capsule's inertia."""
    start, end = np.asarray(fromto[:3], float), np.asarray(fromto[3:], float)
    axis = (end - start) / np.linalg.norm(end - start)
    return np.concatenate([start - 0.5 * radius * axis, end + 0.5 * radius * axis])


@functools.cache
def _compiled_body_inertials(xml: str) -> dict[str, tuple]:
    """Per-body (mass, ipos, iquat, diaginertia) of a compiled MJCF string."""
    compiled = mujoco.MjModel.from_xml_string(xml)
    return {
        compiled.body(i).name: (float(compiled.body_mass[i]), compiled.body_ipos[i].copy(),
                                compiled.body_iquat[i].copy(), compiled.body_inertia[i].copy())
        for i in range(1, compiled.nbody)
    }


def apply_legacy_capsule_inertia(root: mjcf.RootElement) -> None:
    """Give every body of ``root`` the explicit inertial legacy MuJoCo computed from its geoms.

    MuJoCo compiles a twin of ``root`` whose capsules are the legacy cylinders; the resulting
    body inertials are written into ``root``, whose geometry stays as it was.
    """
    capsules = [g for g in root.find_all("geom") if g.type == "capsule"]
    saved = [(g.fromto, g.size) for g in capsules]
    for geom in capsules:
        geom.fromto = legacy_capsule_cylinder(geom.fromto, geom.size[0])
        geom.type, geom.size = "cylinder", geom.size[:1]
    legacy_xml = root.to_xml_string(precision=17)
    for geom, (fromto, size) in zip(capsules, saved):
        geom.type, geom.fromto, geom.size = "capsule", fromto, size
    for name, (mass, ipos, iquat, inertia) in _compiled_body_inertials(legacy_xml).items():
        root.find("body", name).add(
            "inertial", mass=mass, pos=ipos, quat=iquat, diaginertia=inertia)


def update_contact_forces(model: mujoco.MjModel, data: mujoco.MjData) -> None:
    """Fill ``cfrc_ext`` (and ``cacc``/``cfrc_int``) as MuJoCo 1.x did inside every forward pass."""
    mujoco.mj_rnePostConstraint(model, data)
