"""Ctrl-C, SIGTERM and SIGKILL end a run in seconds, and it goes on where it stopped (issue 42):
a score matrix with collector workers and an activation analysis, stopped at seeded random
moments and resumed, end with the counts of runs that were never stopped."""

from __future__ import annotations

import json
import os
import random
import re
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

from conftest import REPO, group_alive_after

from torchrl_adv.pipelines import runs
from torchrl_adv.pipelines.runs import interrupts

MATRIX = ["-m", "+experiment=score_matrix_ysnp", "victim=ZooV1", "opponent=Zero,Rand",
          "episodes=4", "env.num_envs=2", "env.num_workers=2", "env.game.episode_limit=40",
          "progress=false"]
ACTIVATIONS = ["+experiment=activations", "timesteps=300", "opponents=[Zero]",
               "gmm.components=[2]", "gmm.covariances=[diag]", "tsne.perplexity=5",
               "tsne.per_opponent=30", "env.num_envs=2", "progress=false"]
EXIT_CODES = {signal.SIGINT: 130, signal.SIGTERM: 143, signal.SIGKILL: -signal.SIGKILL}


def _terminal_signals() -> None:
    """SIGINT as a terminal leaves it, whatever the tests were started with (a job started in
    the background of a script inherits SIGINT ignored)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def start(arguments: list[str]) -> subprocess.Popen:
    """``python run.py ARGUMENTS`` in a process group of its own, as a terminal starts it."""
    return subprocess.Popen([sys.executable, "run.py", *arguments], cwd=REPO, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            start_new_session=True, preexec_fn=_terminal_signals)


def stop(arguments: list[str], signum: int, started, delay: float
         ) -> subprocess.CompletedProcess:
    """Start the run, and once ``started(line)`` holds for a line of its output (or, with
    ``started`` a run folder's lock, once the lock names the run: it has claimed its folder,
    taking over a killed run's lock) send ``signum`` ``delay`` seconds later to its process
    group (as Ctrl-C, a cluster's ``kill`` or the OOM killer would); wait for it to end."""
    process = start(arguments)
    output = []
    if isinstance(started, Path):
        while lock_holder(started) != process.pid and process.poll() is None:
            time.sleep(0.05)
    else:
        for line in process.stdout:
            output.append(line)
            if started(line):
                break
    time.sleep(delay)
    os.killpg(process.pid, signum)
    output.append(process.communicate(timeout=120)[0])
    assert not group_alive_after(process.pid, seconds=30)  # no worker outlived the run
    return subprocess.CompletedProcess(process.args, process.returncode, "".join(output))


def lock_holder(lock: Path) -> int | None:
    """The pid a run folder's lock names, or None (no lock, or one being written)."""
    try:
        return json.loads(lock.read_text())["pid"]
    except (FileNotFoundError, ValueError, KeyError):
        return None


def finish(arguments: list[str]) -> None:
    subprocess.run([sys.executable, "run.py", *arguments], cwd=REPO, check=True,
                   capture_output=True, timeout=600)


def cell_counts(sweep: Path) -> dict:
    return {path.parent.name: {key: score[key] for key in
                               ("victim", "opponent", "episodes", "opponent_wins",
                                "victim_wins", "ties", "mean_episode_length")}
            for path in sorted(sweep.glob("*/score.json"))
            for score in [json.loads(path.read_text())]}


def density_counts(folder: Path) -> dict:
    density = json.loads((folder / "density.json").read_text())
    return {"chosen": density["chosen"], "opponents": density["opponents"]}


def assert_stopped_in_one_line(result, signum: int) -> str:
    """The run ended with 128 + the signal number and one line naming the command that goes
    on; the command is returned."""
    assert result.returncode == EXIT_CODES[signum], (result.returncode, result.stdout[-3000:])
    if signum == signal.SIGKILL:
        return ""
    assert "Traceback" not in result.stdout, result.stdout[-3000:]
    lines = [line for line in result.stdout.splitlines() if line.startswith("Stopped by")]
    assert len(lines) == 1 and signal.Signals(signum).name in lines[0]
    return lines[0].split("Go on with: ", 1)[1]


def test_a_score_matrix_stopped_again_and_again_ends_as_an_uninterrupted_one(tmp_path,
                                                                              zoo_root):
    zoo = f"zoo.root={zoo_root}"
    uninterrupted = tmp_path / "uninterrupted"
    finish([*MATRIX, zoo, f"hydra.sweep.dir={uninterrupted}"])
    sweep = tmp_path / "stopped"
    first = [*MATRIX, zoo, f"hydra.sweep.dir={sweep}"]
    arguments = first
    moments = random.Random(42)
    for signum, job in ((signal.SIGINT, 0), (signal.SIGTERM, 0), (signal.SIGKILL, 1),
                        (signal.SIGINT, 1)):
        result = stop(arguments, signum, lambda line: f"#{job} : " in line,
                      delay=moments.uniform(0, 3))
        resume = assert_stopped_in_one_line(result, signum)
        if resume:
            assert shlex.split(resume)[2:] == [*first, "resume=true"]
            assert not list(sweep.glob(f"*/{runs.LOCK_NAME}"))
        arguments = [*first, "resume=true"]
    finish(arguments)
    assert cell_counts(sweep) == cell_counts(uninterrupted)
    assert len(cell_counts(sweep)) == 2 and (sweep / "matrix.csv").is_file()


def test_an_activation_analysis_stopped_again_and_again_ends_as_an_uninterrupted_one(
        tmp_path, zoo_root):
    zoo = f"zoo.root={zoo_root}"
    uninterrupted = tmp_path / "uninterrupted"
    finish([*ACTIVATIONS, zoo, f"hydra.run.dir={uninterrupted}"])
    folder = tmp_path / "stopped"
    arguments = [*ACTIVATIONS, zoo, f"hydra.run.dir={folder}"]
    moments = random.Random(7)
    for signum in (signal.SIGTERM, signal.SIGKILL, signal.SIGINT):
        result = stop(arguments, signum, folder / runs.LOCK_NAME, delay=moments.uniform(0, 3))
        resume = assert_stopped_in_one_line(result, signum)
        if resume:
            assert re.search(r"hydra\.run\.dir=\S+ resume=true$", resume)
            assert not (folder / runs.LOCK_NAME).exists()
        arguments = [*ACTIVATIONS, zoo, f"hydra.run.dir={folder}", "resume=true"]
    finish(arguments)
    assert density_counts(folder) == density_counts(uninterrupted)


def test_a_stop_signal_while_workers_start_waits_for_them_then_shuts_them_down():
    """A Ctrl-C that comes while a collector starts its workers is held until it is made
    (a worker still starting would find its queues gone), then it is shut down and the run
    stops; without one the collector is returned as it is."""
    class Collector:
        shut_down = False

        def shutdown(self):
            self.shut_down = True

    def make_while_ctrl_c_comes():
        os.kill(os.getpid(), signal.SIGINT)
        made.append(Collector())  # still reached: the signal waits
        return made[-1]

    made: list = []
    previous = signal.signal(signal.SIGINT, interrupts._stop)
    try:
        assert not interrupts.start_workers(Collector).shut_down
        try:
            interrupts.start_workers(make_while_ctrl_c_comes)
            raise AssertionError("the held Ctrl-C was lost")
        except interrupts.Interrupted as stopped:
            assert stopped.signum == signal.SIGINT
        assert made and made[0].shut_down
        assert signal.pthread_sigmask(signal.SIG_BLOCK, set()) == set()  # unblocked again
    finally:
        signal.signal(signal.SIGINT, previous)
        interrupts._received.clear()
