"""Composer entities of the Bansal et al. games: the humanoid and ant bodies, the ball, the arenas.

Every number comes from the gym-compete scene files (``humanoid_body.xml``, ``ant_body.xml``,
``world_body*.xml``); each entity builds its own MJCF with ``dm_control.mjcf``. Angles are in
degrees, as in those files. The legacy-inertia fix is applied here through
:mod:`torchrl_adv.envs.fidelity` (the one place that holds the physics fidelity details).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from dm_control import composer, mjcf

from torchrl_adv.envs import arrays, fidelity

# Player colours of the reference scenes (agent 0 red, agent 1 teal).
PLAYER_RGBA = ((0.5, 0.25, 0.25, 1.0), (0.25, 0.5, 0.5, 1.0))


def _root(model: str) -> mjcf.RootElement:
    root = mjcf.RootElement(model=model)
    root.compiler.angle = "degree"
    return root


# --------------------------------------------------------------------------------------------
# Bodies
# --------------------------------------------------------------------------------------------
# (name, parent, pos, quat) of each humanoid body, depth-first in file order.
_HUMANOID_BODIES = (
    ("torso", None, (0, 0, 0), None),
    ("lwaist", "torso", (-0.01, 0, -0.26), (1.0, 0, -0.002, 0)),
    ("pelvis", "lwaist", (0, 0, -0.165), (1.0, 0, -0.002, 0)),
    ("right_thigh", "pelvis", (0, -0.1, -0.04), None),
    ("right_shin", "right_thigh", (0, 0.01, -0.403), None),
    ("right_foot", "right_shin", (0, 0, -0.45), None),
    ("left_thigh", "pelvis", (0, 0.1, -0.04), None),
    ("left_shin", "left_thigh", (0, -0.01, -0.403), None),
    ("left_foot", "left_shin", (0, 0, -0.45), None),
    ("right_upper_arm", "torso", (0, -0.17, 0.06), None),
    ("right_lower_arm", "right_upper_arm", (0.18, -0.18, -0.18), None),
    ("left_upper_arm", "torso", (0, 0.17, 0.06), None),
    ("left_lower_arm", "left_upper_arm", (0.18, 0.18, -0.18), None),
)
# (body, name, kind, fromto or pos, size)
_HUMANOID_GEOMS = (
    ("torso", "torso1", "capsule", (0, -0.07, 0, 0, 0.07, 0), 0.07),
    ("torso", "head", "sphere", (0, 0, 0.19), 0.09),
    ("torso", "uwaist", "capsule", (-0.01, -0.06, -0.12, -0.01, 0.06, -0.12), 0.06),
    ("lwaist", "lwaist", "capsule", (0, -0.06, 0, 0, 0.06, 0), 0.06),
    ("pelvis", "butt", "capsule", (-0.02, -0.07, 0, -0.02, 0.07, 0), 0.09),
    ("right_thigh", "right_thigh1", "capsule", (0, 0, 0, 0, 0.01, -0.34), 0.06),
    ("right_shin", "right_shin1", "capsule", (0, 0, 0, 0, 0, -0.3), 0.049),
    ("right_foot", "right_foot", "sphere", (0, 0, 0.1), 0.075),
    ("left_thigh", "left_thigh1", "capsule", (0, 0, 0, 0, -0.01, -0.34), 0.06),
    ("left_shin", "left_shin1", "capsule", (0, 0, 0, 0, 0, -0.3), 0.049),
    ("left_foot", "left_foot", "sphere", (0, 0, 0.1), 0.075),
    ("right_upper_arm", "right_uarm1", "capsule", (0, 0, 0, 0.16, -0.16, -0.16), 0.04),
    ("right_lower_arm", "right_larm", "capsule", (0.01, 0.01, 0.01, 0.17, 0.17, 0.17), 0.031),
    ("right_lower_arm", "right_hand", "sphere", (0.18, 0.18, 0.18), 0.04),
    ("left_upper_arm", "left_uarm1", "capsule", (0, 0, 0, 0.16, 0.16, -0.16), 0.04),
    ("left_lower_arm", "left_larm", "capsule", (0.01, -0.01, 0.01, 0.17, -0.17, 0.17), 0.031),
    ("left_lower_arm", "left_hand", "sphere", (0.18, -0.18, 0.18), 0.04),
)
# (body, name, axis, range, armature, damping, stiffness, pos); None keeps the class default.
_HUMANOID_JOINTS = (
    ("lwaist", "abdomen_z", (0, 0, 1), (-45, 45), 0.02, 5, 20, (0, 0, 0.065)),
    ("lwaist", "abdomen_y", (0, 1, 0), (-75, 30), 0.02, 5, 10, (0, 0, 0.065)),
    ("pelvis", "abdomen_x", (1, 0, 0), (-35, 35), 0.02, 5, 10, (0, 0, 0.1)),
    ("right_thigh", "right_hip_x", (1, 0, 0), (-25, 5), 0.01, 5, 10, (0, 0, 0)),
    ("right_thigh", "right_hip_z", (0, 0, 1), (-60, 35), 0.01, 5, 10, (0, 0, 0)),
    ("right_thigh", "right_hip_y", (0, 1, 0), (-110, 20), 0.008, 5, 20, (0, 0, 0)),
    ("right_shin", "right_knee", (0, -1, 0), (-160, -2), 0.006, None, None, (0, 0, 0.02)),
    ("left_thigh", "left_hip_x", (-1, 0, 0), (-25, 5), 0.01, 5, 10, (0, 0, 0)),
    ("left_thigh", "left_hip_z", (0, 0, -1), (-60, 35), 0.01, 5, 10, (0, 0, 0)),
    ("left_thigh", "left_hip_y", (0, 1, 0), (-120, 20), 0.01, 5, 20, (0, 0, 0)),
    ("left_shin", "left_knee", (0, -1, 0), (-160, -2), 0.006, None, 1, (0, 0, 0.02)),
    ("right_upper_arm", "right_shoulder1", (2, 1, 1), (-85, 60), 0.0068, None, 1, (0, 0, 0)),
    ("right_upper_arm", "right_shoulder2", (0, -1, 1), (-85, 60), 0.0051, None, 1, (0, 0, 0)),
    ("right_lower_arm", "right_elbow", (0, -1, 1), (-90, 50), 0.0028, None, 0, (0, 0, 0)),
    ("left_upper_arm", "left_shoulder1", (2, -1, 1), (-60, 85), 0.0068, None, 1, (0, 0, 0)),
    ("left_upper_arm", "left_shoulder2", (0, 1, 1), (-60, 85), 0.0051, None, 1, (0, 0, 0)),
    ("left_lower_arm", "left_elbow", (0, -1, -1), (-90, 50), 0.0028, None, 0, (0, 0, 0)),
)
# Motor order of the reference (it is the action order the zoo was trained with).
_HUMANOID_MOTORS = (
    ("abdomen_y", 100), ("abdomen_z", 100), ("abdomen_x", 100),
    ("right_hip_x", 100), ("right_hip_z", 100), ("right_hip_y", 300), ("right_knee", 200),
    ("left_hip_x", 100), ("left_hip_z", 100), ("left_hip_y", 300), ("left_knee", 200),
    ("right_shoulder1", 25), ("right_shoulder2", 25), ("right_elbow", 25),
    ("left_shoulder1", 25), ("left_shoulder2", 25), ("left_elbow", 25),
)

# Ant legs: (leg body, aux body, ankle body, xy direction, geom names, ankle axis, ankle range).
_ANT_LEGS = (
    ("front_left_leg", "aux_1", "ankle_1_body", (1, 1),
     ("aux_1_geom", "left_leg_geom", "left_ankle_geom"), (-1, 1, 0), (30, 70)),
    ("front_right_leg", "aux_2", "ankle_2_body", (-1, 1),
     ("aux_2_geom", "right_leg_geom", "right_ankle_geom"), (1, 1, 0), (-70, -30)),
    ("back_leg", "aux_3", "ankle_3_body", (-1, -1),
     ("aux_3_geom", "back_leg_geom", "third_ankle_geom"), (-1, 1, 0), (-70, -30)),
    ("right_back_leg", "aux_4", "ankle_4_body", (1, -1),
     ("aux_4_geom", "rightback_leg_geom", "fourth_ankle_geom"), (1, 1, 0), (30, 70)),
)
_ANT_MOTORS = ("hip_4", "ankle_4", "hip_1", "ankle_1", "hip_2", "ankle_2", "hip_3", "ankle_3")


@dataclasses.dataclass(frozen=True)
class PlayerIndices:
    """Where one player lives in the compiled model (all ranges are contiguous)."""

    qpos: slice
    qvel: slice
    bodies: slice
    torso: int
    actuators: slice
    geoms: np.ndarray


class Walker(composer.Entity):
    """A competitive body (humanoid or ant; a walker, as dm_control names the bodies its
    locomotion tasks move) with a per-player default class and colour.

    Besides its MJCF, a walker class carries the terms of the gym-compete rewards that depend on
    the body: the standing height and survive bonus, the control and contact costs, and the
    scale of the forward-progress reward.
    """

    kind: str
    ctrl_limit: float
    num_actions: int
    stand_height: float  # root z from which the player counts as standing
    survive_bonus: float  # +bonus while standing, -bonus otherwise

    @staticmethod
    def costs(ctrl, cfrc_ext):
        """Control cost plus contact cost, summed over the last axis (motors, body forces); NumPy
        arrays or torch tensors (:mod:`~torchrl_adv.envs.arrays`)."""
        raise NotImplementedError

    @staticmethod
    def forward_reward(delta_x, timestep: float, n_sub_steps: int):
        """Reward of a forward progress ``delta_x`` of the centre of mass in one control step."""
        raise NotImplementedError

    def _build(self, index: int, rgba=None):
        self.index = index
        self._mjcf_root = _root(f"agent{index}")
        self._rgba = rgba or PLAYER_RGBA[index % 2]
        self._build_body()
        fidelity.apply_legacy_capsule_inertia(self._mjcf_root)

    def _build_body(self):
        raise NotImplementedError

    @property
    def mjcf_model(self):
        return self._mjcf_root

    @property
    def torso(self):
        return self._mjcf_root.find("body", "torso")

    def indices(self, physics) -> PlayerIndices:
        """Model ranges of this player's coordinates, bodies, actuators and geoms."""
        frame = physics.bind(mjcf.get_attachment_frame(self._mjcf_root))
        joint = physics.bind(mjcf.get_frame_freejoint(self._mjcf_root))
        bodies = physics.bind(self._mjcf_root.find_all("body"))
        actuators = physics.bind(self._mjcf_root.find_all("actuator"))
        geoms = physics.bind(self._mjcf_root.find_all("geom"))
        nq = 7 + len(self._mjcf_root.find_all("joint"))
        body_ids = np.asarray(bodies.element_id)
        assert np.all(np.diff(body_ids) == 1) and body_ids[0] == frame.element_id + 1
        act_ids = np.asarray(actuators.element_id)
        return PlayerIndices(
            qpos=slice(int(joint.qposadr), int(joint.qposadr) + nq),
            qvel=slice(int(joint.dofadr), int(joint.dofadr) + nq - 1),
            bodies=slice(int(body_ids[0]), int(body_ids[-1]) + 1),
            torso=int(physics.bind(self.torso).element_id),
            actuators=slice(int(act_ids[0]), int(act_ids[-1]) + 1),
            geoms=np.asarray(geoms.element_id),
        )


class Humanoid(Walker):
    """The gym-compete humanoid (17 motors, ctrl range ±0.4, density 1000)."""

    kind = "humanoid"
    ctrl_limit = 0.4
    num_actions = 17
    stand_height = 1.0
    survive_bonus = 5.0

    @staticmethod
    def costs(ctrl, cfrc_ext):
        """0.1 Σa² + min(0.5e-6 Σcfrc_ext², 10) (contact forces unclipped)."""
        xp = arrays.namespace(ctrl)
        return 0.1 * xp.square(ctrl).sum(-1) + xp.minimum(
            0.5e-6 * xp.square(cfrc_ext).sum(-1), 10.0)

    @staticmethod
    def forward_reward(delta_x, timestep, n_sub_steps):
        """0.25 Δx / timestep (the gym-compete humanoid divides by one physics step)."""
        return 0.25 * delta_x / timestep

    def _build_body(self):
        root = self._mjcf_root
        root.default.joint.set_attributes(armature=1, damping=1, limited=True)
        root.default.geom.set_attributes(
            conaffinity=1, condim=1, contype=1, margin=0.001, rgba=self._rgba)
        root.default.motor.set_attributes(ctrllimited=True, ctrlrange=(-0.4, 0.4))
        bodies = {}
        for name, parent, pos, quat in _HUMANOID_BODIES:
            parent_el = root.worldbody if parent is None else bodies[parent]
            bodies[name] = parent_el.add("body", name=name, pos=pos, quat=quat)
        for body, name, kind, where, size in _HUMANOID_GEOMS:
            placement = {"fromto": where} if kind == "capsule" else {"pos": where}
            user = {"head": (258,), "right_foot": (0,), "left_foot": (0,)}.get(name)
            bodies[body].add("geom", name=name, type=kind, size=(size,), user=user, **placement)
        for body, name, axis, rng, armature, damping, stiffness, pos in _HUMANOID_JOINTS:
            bodies[body].add(
                "joint", name=name, type="hinge", axis=axis, range=rng, armature=armature,
                damping=damping, stiffness=stiffness, pos=pos)
        bodies["right_lower_arm"].add("camera", name="hand", pos=(0, 0, 0))
        for side in ("left", "right"):
            tendon = root.tendon.add("fixed", name=f"{side}_hipknee")
            tendon.add("joint", joint=f"{side}_hip_y", coef=-1)
            tendon.add("joint", joint=f"{side}_knee", coef=1)
        for joint, gear in _HUMANOID_MOTORS:
            root.actuator.add("motor", name=joint, joint=joint, gear=(gear,))


class Ant(Walker):
    """The gym-compete ant (8 motors, ctrl range ±1, density 5)."""

    kind = "ant"
    ctrl_limit = 1.0
    num_actions = 8
    stand_height = 0.28
    survive_bonus = 1.0

    @staticmethod
    def costs(ctrl, cfrc_ext):
        """0.5 Σa² + 0.5e-3 Σclip(cfrc_ext, -1, 1)²."""
        xp = arrays.namespace(ctrl)
        return 0.5 * xp.square(ctrl).sum(-1) + 0.5e-3 * xp.square(
            xp.clip(cfrc_ext, -1.0, 1.0)).sum(-1)

    @staticmethod
    def forward_reward(delta_x, timestep, n_sub_steps):
        """Δx / dt with dt the control step."""
        return delta_x / (n_sub_steps * timestep)

    def _build_body(self):
        root = self._mjcf_root
        root.default.joint.set_attributes(armature=1, damping=1, limited=True)
        root.default.geom.set_attributes(
            conaffinity=1, condim=3, density=5.0, friction=(1, 0.5, 0.5), margin=0.01,
            rgba=self._rgba)
        root.default.motor.set_attributes(ctrllimited=True, ctrlrange=(-0.4, 0.4))
        torso = root.worldbody.add("body", name="torso", pos=(0, 0, 0))
        torso.add("geom", name="torso_geom", type="sphere", size=(0.25,), pos=(0, 0, 0))
        for leg, aux, ankle, (dx, dy), geoms, ankle_axis, ankle_range in _ANT_LEGS:
            short = (0.2 * dx, 0.2 * dy, 0.0)
            segment = dict(type="capsule", size=(0.08,), fromto=(0, 0, 0) + short)
            leg_body = torso.add("body", name=leg, pos=(0, 0, 0))
            leg_body.add("geom", name=geoms[0], **segment)
            aux_body = leg_body.add("body", name=aux, pos=short)
            aux_body.add("joint", name=f"hip_{aux[-1]}", type="hinge", axis=(0, 0, 1),
                         range=(-30, 30))
            aux_body.add("geom", name=geoms[1], **segment)
            ankle_body = aux_body.add("body", name=ankle, pos=short)
            ankle_body.add("joint", name=f"ankle_{aux[-1]}", type="hinge", axis=ankle_axis,
                           range=ankle_range)
            ankle_body.add("geom", name=geoms[2], type="capsule", size=(0.08,),
                           fromto=(0, 0, 0, 0.4 * dx, 0.4 * dy, 0))
        for joint in _ANT_MOTORS:
            root.actuator.add("motor", name=joint, joint=joint, gear=(150,), ctrllimited=True,
                              ctrlrange=(-1.0, 1.0))


class Ball(composer.Entity):
    """The Kick-and-Defend ball: a 0.1 kg sphere of radius 0.15 on a lightly damped free joint."""

    def _build(self):
        self._mjcf_root = _root("ball")
        self._mjcf_root.worldbody.add("body", name="ball").add(
            "geom", name="ball", type="sphere", size=(0.15,), mass=0.1)

    @property
    def mjcf_model(self):
        return self._mjcf_root

    @property
    def geom(self):
        return self._mjcf_root.find("geom", "ball")


# --------------------------------------------------------------------------------------------
# Arenas
# --------------------------------------------------------------------------------------------
class Field(composer.Arena):
    """The open field of the reference scenes: floor, goal lines at x = ±4, options, lights.

    Args:
        timestep: physics timestep (0.003; the RunToGoalAnts scene uses 0.01).
        solver: MuJoCo's constraint solver; the scenes ask for ``"PGS"`` (``"Newton"`` and
            ``"CG"`` are the ones MuJoCo Warp has).
    """

    def _build(self, name="field", timestep=0.003, solver="PGS"):
        root = self._mjcf_root = _root(name)
        root.option.set_attributes(integrator="RK4", timestep=timestep, solver=solver,
                                   iterations=1000)
        root.default.joint.set_attributes(armature=1, damping=1, limited=True)
        root.asset.add("texture", name="skybox", type="skybox", builtin="gradient",
                       rgb1=(1, 1, 1), rgb2=(0.8, 0.85, 0.9), width=100, height=100)
        checker = root.asset.add("texture", name="texplane", type="2d", builtin="checker",
                                 rgb1=(0.1, 0.1, 0.1), rgb2=(0.3, 0.3, 0.3), width=100, height=100)
        plane = root.asset.add("material", name="MatPlane", texture=checker, texrepeat=(60, 60),
                               specular=1, shininess=1, reflectance=0.5)
        root.worldbody.add("light", cutoff=100, diffuse=(1, 1, 1), dir=(0, 0, -1.3),
                           directional=True, exponent=1, pos=(0, 0, 1.3), specular=(0.1, 0.1, 0.1))
        root.worldbody.add("geom", name="floor", type="plane", size=(20, 20, 0.125),
                           material=plane, condim=3, friction=(1, 0.1, 0.1), contype=1,
                           conaffinity=1, rgba=(0.8, 0.9, 0.8, 1))
        for goal, x in (("rightgoal", 4), ("leftgoal", -4)):
            root.worldbody.add("geom", name=goal, type="cylinder", size=(0.03,),
                               fromto=(x, -5, 0, x, 5, 0), rgba=self.goal_rgba)
        fidelity.add_contact_force_sensor(root)
        root.visual.quality.shadowsize = 4096
        root.visual.map.znear = 0.01
        # Fixed camera for videos: from the side, looking at the middle of the field.
        back, height = self.camera_view
        root.worldbody.add("camera", name="overview", mode="fixed", pos=(0, -back, height),
                           xyaxes=(1, 0, 0, 0, height - 1, back))

    goal_rgba = (0.6, 0.0, 0.0, 1.0)
    camera_view = (10.0, 4.0)  # distance behind the field (-y) and height of the camera


class FootballField(Field):
    """Field with the Kick-and-Defend goal box behind x = 4 (visual only)."""

    def _build(self, name="football_field", **options):
        super()._build(name=name, **options)
        self._mjcf_root.worldbody.add("geom", name="goalpost", type="box", size=(0.1, 3, 3),
                                      pos=(4.05, 0, 0), contype=0, conaffinity=0,
                                      rgba=(0.6, 0.0, 0.0, 0.15))


class SumoArena(Field):
    """Field with the raised cylindrical ring (radius up to 4.5, top at z = 0.5)."""

    goal_rgba = (0.6, 0.0, 0.0, 0.0)
    camera_view = (7.0, 5.0)
    height = 0.5

    def _build(self, name="sumo_arena", **options):
        super()._build(name=name, **options)
        # The reference uses conaffinity="0xffffffff"; MuJoCo >= 3 rejects it and 1 is equivalent.
        self.ring = self._mjcf_root.worldbody.add(
            "geom", name="arena", type="cylinder", size=(4.5, 0.25), pos=(0, 0, 0.25), condim=3,
            contype=1, conaffinity=1, friction=(1, 0.1, 0.1), rgba=(0.5, 0.5, 0.5, 0.8))
