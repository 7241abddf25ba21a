"""Run folders and the checks every pipeline makes before it starts work.

Every pipeline's ``run(cfg)`` begins the same way, before any env is built or episode played:

1. :func:`check_settings`: every numeric and choice setting in its allowed range, and the
   device usable (:func:`check_device`);
2. the players resolved (:func:`usage_errors` turns a bad name into a :class:`RunError`);
3. :func:`claim`: the run folder locked for this run alone (``run.lock``), refused if it holds
   results of another run (unless ``resume=true`` goes on with the *same* run, or
   ``overwrite=true`` deletes them), a finished run recognised and left as it is, and the Hydra
   config written to ``.hydra/`` only then.

One module per concept: :mod:`~.errors`, :mod:`~.checks` (settings, device, multiruns,
renderer), :mod:`~.identity` (what makes a run the same run), :mod:`~.lock`,
:mod:`~.checkpoints`, :mod:`~.folders` (what each pipeline writes, :func:`claim`) and
:mod:`~.files` (the records' names, and their paths spelled relative to the project). Training
runs keep their identity in ``checkpoint.pt``; scores and activation analyses in
``score.json`` / ``density.json``. This package is their interface: ``runs.claim``,
``runs.RunError``, ...
"""

from torchrl_adv.pipelines.runs.checkpoints import (
    CHECKPOINT,
    PREVIOUS_CHECKPOINT,
    checkpoint_run,
    read_checkpoint,
    save_checkpoint,
)
from torchrl_adv.pipelines.runs.checks import (
    CheckBeforeStart,
    check_device,
    check_renderer,
    check_settings,
    job_problems,
)
from torchrl_adv.pipelines.runs.errors import (
    ResumableError,
    RunError,
    UnreadableRunFile,
    usage_errors,
)
from torchrl_adv.pipelines.runs.files import (
    DENSITY,
    MULTIRUN_RECORD,
    RESULT,
    SCORE,
    PortableFormatter,
    portable,
    portable_record,
    read_run_json,
    write_record,
)
from torchrl_adv.pipelines.runs.folders import (
    FOLDERS,
    FolderKind,
    Run,
    claim,
    folder_problem,
    output_dir,
    pasteable_override,
    save_hydra_config,
)
from torchrl_adv.pipelines.runs.identity import (
    IDENTITY_DEFAULTS,
    MAY_CHANGE_ON_RESUME,
    PLAYER_PREFIX,
    RENAMED,
    check_same_run,
    config_identity,
    identity_differences,
    run_identity,
)
from torchrl_adv.pipelines.runs.lock import LOCK_NAME, RunLock

__all__ = [
    "CHECKPOINT", "PREVIOUS_CHECKPOINT", "checkpoint_run", "read_checkpoint", "save_checkpoint",
    "CheckBeforeStart", "check_device", "check_renderer", "check_settings",
    "job_problems", "ResumableError", "RunError", "UnreadableRunFile", "usage_errors",
    "DENSITY", "MULTIRUN_RECORD", "RESULT", "SCORE", "PortableFormatter", "portable",
    "portable_record", "read_run_json", "write_record", "FOLDERS", "FolderKind", "Run", "claim",
    "folder_problem", "output_dir", "pasteable_override", "save_hydra_config",
    "IDENTITY_DEFAULTS", "MAY_CHANGE_ON_RESUME", "PLAYER_PREFIX", "RENAMED", "check_same_run",
    "config_identity", "identity_differences", "run_identity", "LOCK_NAME", "RunLock",
]
