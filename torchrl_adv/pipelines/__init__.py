"""The pipelines: scoring, the learner pipeline (attack and defence), activations, videos.

Importing them quiets the known noise of the libraries underneath, at its source, so that a
run's console shows its progress bar and what matters: TorchRL's deprecation warnings about its
own weight-updater classes (raised as TorchRL defines them, not by anything a run does), and
the INFO lines PyOpenGL and absl (dm_control) log on import.
"""

import logging
import warnings

with warnings.catch_warnings():  # TorchRL warns as it defines the classes, once, on import
    warnings.filterwarnings("ignore", message=r"Creating \w+ which inherits from "
                            "WeightUpdaterBase", category=DeprecationWarning)
    import torchrl.collectors  # noqa: F401
for _name in ("OpenGL.acceleratesupport", "absl"):
    logging.getLogger(_name).setLevel(logging.WARNING)

from torchrl_adv.pipelines import settings  # noqa: E402,F401  (the config schema, registered)
