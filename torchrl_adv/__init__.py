"""torchrl-adv: attack, evaluate, analyse and defend RL policies with adversarial policies."""

import os

# Offscreen rendering (videos) on a machine without a display: MuJoCo's EGL backend, unless the
# user chose one (MUJOCO_GL=egl|osmesa|glfw). It must be set before dm_control is imported.
if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"

# tensordict 0.14 looks for pandas (importlib.util.find_spec) on every tensor a TensorDictModule
# writes; with pandas already imported that check is a dict look-up (50 us -> 2 us per tensor).
import pandas  # noqa: F401
