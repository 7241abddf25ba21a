"""Entry point of every pipeline: ``python run.py +experiment=<name> [overrides]``.

Experiments live in ``conf/experiment/``: ``score``, ``score_matrix``, ``attack_kad``,
``attack_ysnp``, ``attack_sumo_humans``, ``attack_sumo_ants``, ``activations``, ``defend_ysnp``,
``reattack`` and others. ``python run.py --help`` lists the config groups.
"""

from __future__ import annotations

import importlib
import os
import signal
import sys

if __name__ == "__main__":  # not in the collector workers, which import this file too
    # A Ctrl-C or SIGTERM while the libraries below load (seconds) waits for the handlers that
    # end the run in one line (interrupts.stop_on_signals unblocks it), not an import's traceback.
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})

import hydra  # noqa: E402
from omegaconf import DictConfig  # noqa: E402

import torchrl_adv.pipelines  # noqa: E402,F401  (registers the config schema, quiets known noise)
from torchrl_adv.pipelines.runs import interrupts  # noqa: E402

PIPELINES = {
    "score": "torchrl_adv.pipelines.score",
    "attack": "torchrl_adv.pipelines.attack",
    "activations": "torchrl_adv.pipelines.activations",
    "defend": "torchrl_adv.pipelines.defend",
}


def resume_command() -> str:
    """The command that goes on with this run (or multirun) where it stopped."""
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    if not HydraConfig.initialized():  # stopped before Hydra had made the config
        return interrupts.resume_command(sys.argv)
    hydra_cfg = HydraConfig.get()
    if hydra_cfg.mode == RunMode.MULTIRUN:
        return interrupts.resume_command(sys.argv, "hydra.sweep.dir", hydra_cfg.sweep.dir)
    return interrupts.resume_command(sys.argv, "hydra.run.dir", hydra_cfg.runtime.output_dir)


@hydra.main(version_base=None, config_path="conf", config_name="config")
def main(cfg: DictConfig):
    if cfg.pipeline not in PIPELINES:
        sys.exit("Choose an experiment: python run.py +experiment=<name>, e.g. "
                 "+experiment=attack_kad or +experiment=score (see conf/experiment/).")
    from torchrl_adv.pipelines.runs import ResumableError, RunError

    interrupts.stop_on_signals()
    try:
        with interrupts.stoppable():
            result = importlib.import_module(PIPELINES[cfg.pipeline]).run(cfg)
    except RunError as error:
        # Bad input or a refused run folder: the message says it all (HYDRA_FULL_ERROR=1 for
        # the traceback).
        if os.environ.get("HYDRA_FULL_ERROR") == "1":
            raise
        resume = f" {resume_command()}" if isinstance(error, ResumableError) else ""
        print(f"Error: {error}{resume}", file=sys.stderr)
        sys.exit(1)
    except BaseException:
        # Stopped by a signal, whatever a library made of it: one line, not its traceback.
        if interrupts.received() is None or os.environ.get("HYDRA_FULL_ERROR") == "1":
            raise
        interrupts.end_interrupted(resume_command())
    if interrupts.received() is not None:  # swallowed on the way: the run still stops here
        interrupts.end_interrupted(resume_command())
    # Sweepers that optimise (Optuna) read a number: the pipeline's objective.
    return result.get("objective", None) if isinstance(result, dict) else result


if __name__ == "__main__":
    interrupts.stop_on_signals()
    main()
    if interrupts.received() is not None:  # held after the last job (its callbacks, a merge)
        interrupts.end_interrupted(resume_command())
