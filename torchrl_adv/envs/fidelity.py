"""The physics fidelity fixes that make modern MuJoCo play like the one the zoo was trained on.

Both fixes of the games spec live here and nowhere else:

1. **Legacy capsule inertia** (:func:`apply_legacy_capsule_inertia`). MuJoCo before 2.1.2 gave a
   capsule the mass and inertia of a solid cylinder spanning its segment extended by r/2 at each
   end (no hemispheres). We let MuJoCo itself compute each body's inertia from such cylinders and
   write the result into the body as an explicit ``<inertial>``: the model keeps its capsules for
   collisions and rendering, and carries the legacy masses (humanoid 39.65 kg, ant 0.879 kg).
2. **Contact forces** (:func:`add_contact_force_sensor`). Modern MuJoCo fills ``cfrc_ext``
   only in ``mj_rnePostConstraint``, which its forward pass runs only for a sensor that needs
   it. Every arena carries such a sensor, so that every forward pass — each physics substep's,
   each reset's — fills ``cfrc_ext`` inside MuJoCo, on every physics backend alike. After a
   control step the contact forces (observations, contact costs) and the contacts (the touch
   rules, read through contact sensors) are those of the forward pass at the start of the
   step's last substep, where MuJoCo evaluates sensors; the other derived quantities (cinert,
   cvel, ...) are what ``mj_step`` leaves, from its last RK4 stage. (Before the physics
   backends, ``mj_rnePostConstraint`` was called after ``mj_step``, on the data of that last RK4
   stage: the contacts of a state a substep later. A threaded batch of simulations,
   ``mujoco.batch``, has no way to make that call; see README "The games".)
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


def add_contact_force_sensor(root: mjcf.RootElement) -> None:
    """Give the scene ``root`` an accelerometer at the origin: a sensor that needs
    ``mj_rnePostConstraint``, so that every forward pass fills ``cfrc_ext``."""
    site = root.worldbody.add("site", name="contact_force_probe", pos=(0, 0, 0), size=(0.01,),
                              rgba=(0, 0, 0, 0))
    root.sensor.add("accelerometer", name="contact_force_probe", site=site)
