"""The checks every pipeline makes before it starts work: settings in their ranges (each
pipeline's schema, :data:`~.settings.PIPELINE_SETTINGS`), the device, every job of a multirun
(:class:`CheckBeforeStart`, a Hydra callback), the renderer."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import torch
from hydra.experimental.callback import Callback
from omegaconf import OmegaConf

from torchrl_adv.modules import atomic_write
from torchrl_adv.pipelines.runs.errors import RunError
from torchrl_adv.pipelines.runs.files import MULTIRUN_RECORD, portable
from torchrl_adv.pipelines.runs.folders import folder_problem
from torchrl_adv.pipelines.settings import PIPELINE_SETTINGS, setting_problems


def check_settings(cfg, pipeline: str) -> None:
    """Refuse (:class:`RunError`, every problem at once) settings outside their range
    (:func:`~.settings.setting_problems`: the pipeline's schema and the rules between
    settings) and a device this machine lacks."""
    problems = setting_problems(cfg, pipeline)
    if problems:
        raise RunError("Invalid settings:\n  " + "\n  ".join(problems))
    check_device(str(cfg.get("device", "cpu")))


def check_device(device: str) -> torch.device:
    """``device`` as a ``torch.device``, or a :class:`RunError` saying what this machine lacks
    (a CUDA build of torch, a visible GPU) and how to get it."""
    try:
        parsed = torch.device(device)
    except (RuntimeError, ValueError):
        raise RunError(f"device must be cpu, cuda or cuda:<index>, got {device!r}") from None
    if parsed.type == "cuda":
        version = torch.__version__.split("+")[0]
        if torch.version.cuda is None and torch.version.hip is None:
            raise RunError(
                f"device={device}, but this torch ({torch.__version__}) is a CPU-only build: it "
                "has no CUDA. Install a CUDA build of the same version into this environment, "
                f"e.g. pip install torch=={version} --index-url "
                "https://download.pytorch.org/whl/<cuda tag, e.g. cu128> (the tag for your "
                "driver: https://pytorch.org/get-started/locally/), or use device=cpu.")
        if not torch.cuda.is_available():
            raise RunError(
                f"device={device}, but torch {torch.__version__} (CUDA {torch.version.cuda}) "
                "finds no GPU: no NVIDIA driver, or CUDA_VISIBLE_DEVICES hides the GPUs (check "
                "nvidia-smi), or use device=cpu.")
        if parsed.index is not None and parsed.index >= torch.cuda.device_count():
            raise RunError(f"device={device}, but this machine has "
                           f"{torch.cuda.device_count()} GPU(s): cuda:0 to "
                           f"cuda:{torch.cuda.device_count() - 1}")
    elif parsed.type == "mps":
        if not torch.backends.mps.is_available():
            raise RunError(f"device={device}, but this machine has no usable Apple GPU (MPS)")
    elif parsed.type != "cpu":
        raise RunError(f"device must be cpu, cuda or cuda:<index>, got {device!r}")
    return parsed


def job_problems(config) -> list[str]:
    """Every job of a multirun of Hydra's basic sweeper composed and its settings checked
    (:func:`check_settings`) before any job starts: one line per bad job, naming its
    overrides."""
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper

    loader = GlobalHydra.instance().config_loader()
    params = config.hydra.sweeper.get("params") or {}
    arguments = [f"{key}={value}" for key, value in params.items()]
    arguments += list(config.hydra.overrides.task)
    overrides = OverridesParser.create(config_loader=loader).parse_overrides(arguments)
    problems = []
    for batch in BasicSweeper.split_arguments(overrides, None):
        for job in batch:
            try:
                job_cfg = loader.load_sweep_config(config, list(job))
                if job_cfg.get("pipeline") in PIPELINE_SETTINGS:
                    check_settings(job_cfg, job_cfg.pipeline)
            except Exception as error:  # a job Hydra cannot compose, or bad settings
                why = str(error).removeprefix("Invalid settings:\n  ").replace("\n  ", "; ")
                problems.append(f"{' '.join(job)}: {why}")
    return problems


class CheckBeforeStart(Callback):
    """Hydra callback (``conf/config.yaml``): the run folder (a single run) or the sweep folder
    and every job's settings (a multirun of the basic sweeper) checked before any work, every
    problem at once, the message alone."""

    BASIC_SWEEPER = "hydra._internal.core_plugins.basic_sweeper.BasicSweeper"

    def on_run_start(self, config, **kwargs) -> None:
        self._refuse([folder_problem(config.hydra.run.dir, "hydra.run.dir")])

    def on_multirun_start(self, config, **kwargs) -> None:
        problems = [folder_problem(config.hydra.sweep.dir, "hydra.sweep.dir")]
        if config.hydra.sweeper.get("_target_") == self.BASIC_SWEEPER:
            bad = job_problems(config)
            if bad:
                problems.append(f"{len(bad)} job(s) of this multirun are invalid; none was "
                                "started:\n  " + "\n  ".join(bad))
        self._refuse(problems)

    def on_job_start(self, config, **kwargs) -> None:
        """A multirun's ``multirun.yaml`` (Hydra's record of the sweep) made :func:`portable`."""
        from hydra.types import RunMode

        record = Path(config.hydra.sweep.dir) / MULTIRUN_RECORD
        if config.hydra.mode == RunMode.MULTIRUN and record.is_file():
            text = record.read_text(encoding="utf-8")
            if portable(text) != text:
                with atomic_write(record, "w", encoding="utf-8") as partial:
                    partial.write(portable(text))

    @staticmethod
    def _refuse(problems: list[str | None]) -> None:
        problems = [problem for problem in problems if problem]
        if not problems:
            return
        if os.environ.get("HYDRA_FULL_ERROR") == "1":
            raise RunError("\n".join(problems))
        print("Error: " + "\n".join(problems), file=sys.stderr)
        raise SystemExit(1)


# ---- rendering --------------------------------------------------------------------------------
_RENDER_PROBE = """
import os
try:
    from dm_control import mujoco
    physics = mujoco.Physics.from_xml_string(
        "<mujoco><worldbody><light pos='0 0 2'/><geom size='0.1'/></worldbody></mujoco>")
    physics.render(16, 16)
except Exception as error:
    print(f"{type(error).__name__}: {error}", flush=True)
    os._exit(1)
os._exit(0)
"""


def check_renderer() -> None:
    """Render one tiny frame in a child process with this process's ``MUJOCO_GL``; a
    :class:`RunError` saying what to install if it fails (no episode is played first, and this
    process never holds a half-made OpenGL context)."""
    probe = subprocess.run([sys.executable, "-c", _RENDER_PROBE], capture_output=True,
                           text=True, env=os.environ.copy(), timeout=300)
    if probe.returncode != 0:
        why = probe.stdout.strip() or probe.stderr.strip().splitlines()[-1:] or ["no output"]
        raise RunError(
            f"render=true, but offscreen rendering fails with "
            f"MUJOCO_GL={os.environ.get('MUJOCO_GL', 'auto')} ({''.join(why)}). Install EGL "
            "(Debian: apt install libegl1 libgl1-mesa-dri) and set MUJOCO_GL=egl, or OSMesa "
            "(apt install libosmesa6) and set MUJOCO_GL=osmesa; or score without render=true.")
