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
import threading

import hydra
from omegaconf import DictConfig

import torchrl_adv.pipelines  # noqa: F401  (registers the config schema, quiets known noise)

PIPELINES = {
    "score": "torchrl_adv.pipelines.score",
    "attack": "torchrl_adv.pipelines.attack",
    "activations": "torchrl_adv.pipelines.activations",
    "defend": "torchrl_adv.pipelines.defend",
}


def exit_on_sigterm(signum, frame):
    """End the run as Ctrl-C ends it: its ``finally`` blocks run, so the run folder's lock is
    released, collector workers are shut down and wandb closes. The last checkpoint is kept:
    ``resume=true`` goes on from it."""
    raise SystemExit(128 + signum)


def stop_on_sigterm() -> None:
    """Make SIGTERM (``kill``, ``timeout``, a cluster's time limit or preemption) end the run as
    Ctrl-C does, unless a launcher has installed its own handler (kept) or runs the job off the
    main thread (where Python cannot install one)."""
    if threading.current_thread() is threading.main_thread() \
            and signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
        signal.signal(signal.SIGTERM, exit_on_sigterm)


@hydra.main(version_base=None, config_path="conf", config_name="config")
def main(cfg: DictConfig):
    if cfg.pipeline not in PIPELINES:
        sys.exit("Choose an experiment: python run.py +experiment=<name>, e.g. "
                 "+experiment=attack_kad or +experiment=score (see conf/experiment/).")
    from torchrl_adv.pipelines.runs import RunError

    stop_on_sigterm()
    try:
        result = importlib.import_module(PIPELINES[cfg.pipeline]).run(cfg)
    except RunError as error:
        # Bad input or a refused run folder: the message says it all (HYDRA_FULL_ERROR=1 for
        # the traceback).
        if os.environ.get("HYDRA_FULL_ERROR") == "1":
            raise
        print(f"Error: {error}", file=sys.stderr)
        sys.exit(1)
    # Sweepers that optimise (Optuna) read a number: the pipeline's objective.
    return result.get("objective", None) if isinstance(result, dict) else result


if __name__ == "__main__":
    main()
