"""The reliability tour: bad inputs and faults tried from the command line, as a careless or
hostile user would, each judged clean or not, into a markdown table.

    python scripts/reliability_tour.py --zoo-root ../shared/agent-zoo --out results/reliability

A case is clean when the run does what the case expects: a refusal ends with exit code 1 and
one ``Error:`` line (no traceback) naming what is wrong, and changes nothing; a stop signal ends
the run within seconds with one line saying how to resume, and the resumed run ends as an
uninterrupted one; damaged data is refused, not read. Everything happens in a temporary folder
with a copy of ``policies/`` as the library: the project's own files are never touched. The
cases are those of issue 42 and of the first round (the first round's own list was not kept;
these are the cases its summary names, and the issue's).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import pickle
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
CASES: list[tuple[str, str, callable]] = []


def case(section: str, title: str):
    def register(function):
        CASES.append((section, title, function))
        return function
    return register


class Tour:
    def __init__(self, zoo_root: Path, folder: Path):
        self.zoo_root, self.folder = zoo_root.resolve(), folder
        self.library = folder / "library"
        shutil.copytree(REPO / "policies", self.library)
        self.env = {**os.environ, "WANDB_MODE": "disabled", "HYDRA_FULL_ERROR": "0"}
        self.count = 0

    def dir(self, name: str) -> Path:
        self.count += 1
        return self.folder / f"{self.count:02d}_{name}"

    def common(self, library: Path | None = None) -> list[str]:
        return [f"zoo.root={self.zoo_root}", f"zoo.library={library or self.library}",
                "progress=false", "wandb.mode=disabled"]

    def score(self, *overrides, library=None) -> list[str]:
        return ["+experiment=score", "episodes=2", "env.num_envs=2", "env.num_workers=1",
                *self.common(library), *overrides]

    def attack(self, *overrides, frames=256, workers=1) -> list[str]:
        return ["+experiment=attack_ysnp", "ppo=smoke", f"ppo.collector.total_frames={frames}",
                "ppo.collector.frames_per_batch=128", "ppo.eval.every=256",
                "ppo.eval.episodes=2", "ppo.eval.final_episodes=2", "env.num_envs=2",
                f"env.num_workers={workers}", *self.common(), *overrides]

    def matrix(self, sweep: Path, *overrides) -> list[str]:
        return ["-m", "+experiment=score_matrix_ysnp", "victim=ZooV1", "env.num_envs=2",
                "env.num_workers=1", *self.common(), f"hydra.sweep.dir={sweep}", *overrides]

    def activations(self, *overrides) -> list[str]:
        return ["+experiment=activations", "timesteps=300", "opponents=[Zero]",
                "gmm.components=[2]", "gmm.covariances=[diag]", "tsne.perplexity=5",
                "tsne.per_opponent=30", "env.num_envs=2", *self.common(), *overrides]

    def run(self, arguments, folder: Path | None = None, timeout=900, **kwargs):
        command = [sys.executable, "run.py", *arguments]
        if folder is not None:
            command.append(f"hydra.run.dir={folder}")
        return subprocess.run(command, cwd=REPO, capture_output=True, text=True,
                              timeout=timeout, env=self.env, **kwargs)

    def start(self, arguments, folder: Path | None = None):
        command = [sys.executable, "run.py", *arguments]
        if folder is not None:
            command.append(f"hydra.run.dir={folder}")
        return subprocess.Popen(command, cwd=REPO, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True, env=self.env,
                                start_new_session=True)


def error_line(result) -> str:
    """The run's message: from its ``Error:`` line on, else stderr's first lines (Hydra's
    own errors), warnings aside."""
    lines = [line for line in result.stderr.splitlines() if line.strip()
             and "Warning" not in line and "HYDRA_FULL_ERROR" not in line]
    first = next((i for i, line in enumerate(lines) if line.startswith("Error:")), None)
    shown = (lines[first:first + 3] if first is not None  # the message with its indented lines
             else [line for line in lines if not line.startswith("  ")][:3])
    return " / ".join(line.strip() for line in shown)[:400]


def refused(result, *needles) -> tuple[bool, str]:
    """Exit code 1, no traceback, every needle in the message."""
    line = error_line(result)
    ok = (result.returncode == 1 and "Traceback" not in result.stderr
          and all(needle in result.stderr for needle in needles))
    return ok, line if ok else f"rc={result.returncode}: {result.stderr[-600:]!r}"


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def tree(folder: Path) -> dict:
    return {str(p.relative_to(folder)): (digest(p), p.stat().st_mtime_ns)
            for p in sorted(folder.rglob("*")) if p.is_file() and p.suffix != ".log"}


def stop_after(tour: Tour, arguments, folder, ready, signum, timeout=600):
    """Start a run, wait until ``ready()`` holds, send ``signum`` to its process group (as a
    terminal's Ctrl-C does); (result stderr, seconds from the signal to the exit, rc)."""
    process = tour.start(arguments, folder)
    began = time.monotonic()
    while not ready() and process.poll() is None and time.monotonic() - began < timeout:
        time.sleep(0.5)
    if process.poll() is not None:
        return process.communicate()[1], 0.0, process.returncode, False
    os.killpg(process.pid, signum)
    sent = time.monotonic()
    _, stderr = process.communicate(timeout=120)
    return stderr, time.monotonic() - sent, process.returncode, True


def uninterrupted_matrix(tour: Tour, name: str, *overrides) -> str:
    """The ``matrix.csv`` of the same matrix run without interruption, in its own folder."""
    folder = tour.dir(name)
    tour.run(tour.matrix(folder, *overrides))
    return (folder / "matrix.csv").read_text()


def one_line_resume(stderr: str) -> bool:
    lines = [line for line in stderr.strip().splitlines() if line.strip()]
    return ("Traceback" not in stderr and bool(lines) and "resume=true" in lines[-1])


def malicious(path: Path, marker: Path) -> Path:
    class RunsCode:
        def __reduce__(self):
            return (os.system, (f"touch {marker}",))

    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(pickle.dumps({"network": RunsCode()}))
    return path


# ---- data lost ---------------------------------------------------------------------------
@case("data lost", "a smoke defence with the default save_as (ZooSV1) leaves the published "
                   "policy as it is")
def defend_smoke(tour: Tour):
    published = tour.library / "you_shall_not_pass" / "ZooSV1.pt"
    before = digest(published)
    result = tour.run(["+experiment=defend_ysnp", *tour.attack()[1:], "defence.adversary=Rand"],
                      tour.dir("defend_smoke"))
    ok, line = refused(result, "never replaces")
    return ok and digest(published) == before, line


@case("data lost", "a refused matrix resume (episodes 2 -> 3) changes nothing, multirun.yaml "
                   "included")
def refused_matrix_resume(tour: Tour):
    sweep = tour.dir("matrix")
    tour.matrix_sweep = sweep
    first = tour.run(tour.matrix(sweep, "opponent=Zero,Rand", "episodes=2"))
    if first.returncode != 0:
        return False, f"the matrix itself failed: {first.stderr[-400:]!r}"
    before = tree(sweep)
    result = tour.run(tour.matrix(sweep, "opponent=Zero,Rand", "episodes=3", "resume=true"))
    ok, line = refused(result, "episodes: 2 -> 3")
    return ok and tree(sweep) == before, line


# ---- silent wrong results ----------------------------------------------------------------
@case("wrong results", "two different policies named Adv1 are two matrix cells, not one pooled")
def pooled_cell(tour: Tour):
    from torchrl_adv.modules import make_trainable_policy, save_policy

    other = save_policy(tour.folder / "other" / "Adv1.pt",
                        make_trainable_policy("you_shall_not_pass", "blocker").network,
                        {"game": "you_shall_not_pass", "group": "blocker"})
    sweep = tour.dir("matrix_two_adv1")
    result = tour.run(tour.matrix(sweep, f"opponent=Adv1,{other}", "episodes=2"))
    if result.returncode != 0:
        return False, f"rc={result.returncode}: {result.stderr[-400:]!r}"
    text = (sweep / "matrix.csv").read_text()
    labels = [column for column in text.splitlines()[0].split(",") if "Adv1" in column]
    rows = [line for line in text.splitlines() if "Adv1" in line]
    return (len(labels) == 2 or len(rows) == 2), f"cells: {labels or [r[:60] for r in rows]}"


@case("wrong results", "a matrix resumed with fewer opponents drops the missing one's cell")
def dropped_opponent(tour: Tour):
    sweep = tour.matrix_sweep
    result = tour.run(tour.matrix(sweep, "opponent=Zero", "episodes=2", "resume=true"))
    text = (sweep / "matrix.csv").read_text()
    ok = result.returncode == 0 and "Rand" not in text and "Zero" in text
    return ok, "matrix.csv: " + text.splitlines()[0][:120] if ok else result.stderr[-400:]


@case("wrong results", "the Kick and Defend keeper adversary is refused as the kicker victim")
def wrong_seat(tour: Tour):
    return refused(tour.run(tour.score("env=kad", "victim=Adv1"), tour.dir("wrong_seat")),
                   "cannot play the kicker", "trained as the keeper")


@case("wrong results", "a truncated activations.memmap is refused on load, not half zeros")
def truncated_memmap(tour: Tour):
    folder = tour.dir("activations")
    tour.activations_folder = folder
    result = tour.run(tour.activations("env.game.episode_limit=5"), folder)
    if result.returncode != 0:
        return False, f"the analysis failed: {result.stderr[-400:]!r}"
    [data] = list((folder / "datasets").glob("*Zero*/activations.memmap"))
    data.write_bytes(data.read_bytes()[: data.stat().st_size // 2])
    from torchrl_adv.pipelines import activations

    try:
        activations.load(data.parent)
    except ValueError as error:
        return "damaged" in str(error), str(error)[:200]
    return False, "loaded without a complaint"


@case("wrong results", "env.game.episode_limit=5 reaches the activations env (episodes <= 5 "
                       "steps)")
def activations_episode_limit(tour: Tour):
    from tensordict import TensorDict

    folder = tour.activations_folder
    lengths = []
    for path in (folder / "datasets").glob("*"):
        if "Zero" in path.name:
            continue  # truncated by the case above
        dataset = TensorDict.load_memmap(path)
        lengths.append(int(dataset["step"].max()) + 1)
    return bool(lengths) and max(lengths) <= 5, f"longest recorded episode: {lengths} steps"


# ---- tracebacks or hangs -----------------------------------------------------------------
@case("stops", "Ctrl-C on a score matrix with 2 workers ends it in seconds with one resume "
               "line; the resume gives the same counts as an uninterrupted matrix")
def ctrl_c_matrix(tour: Tour):
    sweep = tour.dir("matrix_ctrl_c")
    arguments = tour.matrix(sweep, "opponent=Zero,Rand", "episodes=2", "env.num_workers=2")
    stderr, seconds, rc, sent = stop_after(
        tour, arguments, None, lambda: any(sweep.glob("*/run.lock")), signal.SIGINT)
    time.sleep(2)
    clean = sent and one_line_resume(stderr) and rc != 0
    resumed = tour.run([*arguments, "resume=true"])
    same = resumed.returncode == 0 and (sweep / "matrix.csv").read_text() == uninterrupted_matrix(
        tour, "matrix_full_2_workers", "opponent=Zero,Rand", "episodes=2", "env.num_workers=2")
    tour.ctrl_c_seconds = seconds
    return clean and same, (f"exited {seconds:.1f} s after the signal: "
                            f"{stderr.strip().splitlines()[-1] if stderr.strip() else ''!r}; "
                            f"resumed matrix equal: {same}")


@case("stops", "Ctrl-C on an attack: one line, the lock released; SIGTERM the same; the resumed "
               "run reaches its frames")
def ctrl_c_attack(tour: Tour):
    folder = tour.dir("attack_ctrl_c")
    tour.attack_folder = folder
    arguments = [*tour.attack(frames=1024), "resume=true"]
    notes = []
    for signum in (signal.SIGINT, signal.SIGTERM):
        stderr, seconds, rc, sent = stop_after(
            tour, arguments, folder, lambda: (folder / "checkpoint.pt").exists() and
            len((folder / "metrics.csv").read_text().splitlines()) > 1 +
            (signum == signal.SIGTERM) * 2, signum)
        ok = sent and one_line_resume(stderr) and not (folder / "run.lock").exists()
        notes.append(f"{signal.Signals(signum).name}: {'clean' if ok else 'NOT clean'}, "
                     f"{seconds:.1f} s")
        if not ok:
            return False, f"{notes}: {stderr[-500:]!r}"
    resumed = tour.run(arguments, folder)
    done = resumed.returncode == 0 and json.loads(
        (folder / "result.json").read_text())["frames"] == 1024
    return done, "; ".join(notes) + f"; resumed to 1024 frames: {done}"


@case("stops", "a full disk (file-size limit) during a checkpoint write says so; the previous "
               "checkpoint survives")
def disk_full(tour: Tour):
    import resource

    folder = tour.dir("disk_full")
    first = [*tour.attack(frames=128), "ppo.eval.final_episodes=0", "resume=true"]
    tour.run(first, folder)
    checkpoint = (folder / "checkpoint.pt").read_bytes()
    size = len(checkpoint) // 2
    result = tour.run([*first, "ppo.collector.total_frames=256"], folder,
                      preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_FSIZE, (size, size)))
    ok, line = refused(result, "the disk is full or a file-size limit was hit")
    return ok and (folder / "checkpoint.pt").read_bytes() == checkpoint, line


@case("damaged input", "an opponent with NaN weights is refused up front, naming the file and "
                       "tensor")
def nan_weights(tour: Tour):
    import torch

    from torchrl_adv.modules import make_trainable_policy, save_policy

    network = make_trainable_policy("you_shall_not_pass", "blocker").network
    with torch.no_grad():
        next(p for n, p in network.named_parameters() if n.endswith("weight"))[0, 0] = \
            float("nan")
    library = tour.folder / "nan_library"
    save_policy(library / "you_shall_not_pass" / "Adv1.pt", network, {"group": "blocker"})
    return refused(tour.run(tour.score("opponent=Adv1", library=library), tour.dir("nan")),
                   "non-finite weights")


@case("damaged input", "no zoo and no network: one line saying how to use a local zoo")
def no_network(tour: Tour):
    unreachable = "http://127.0.0.1:9"
    arguments = [a for a in tour.score() if not a.startswith("zoo.root=")]
    saved = tour.env
    tour.env = {**saved, "https_proxy": unreachable, "HTTPS_PROXY": unreachable}
    try:
        result = tour.run([*arguments, f"zoo.cache_dir={tour.folder / 'empty_cache'}"],
                          tour.dir("no_network"))
    finally:
        tour.env = saved
    return refused(result, "could not download zoo file", "zoo.root=/path/to/agent-zoo")


@case("damaged input", "a truncated score.json is named on resume")
def truncated_score_resume(tour: Tour):
    folder = tour.dir("score_sweep") / "0"
    tour.truncated_sweep = folder.parent
    tour.run(tour.score(), folder)
    path = folder / "score.json"
    path.write_text(path.read_text()[:100])
    return refused(tour.run([*tour.score(), "resume=true"], folder),
                   f"{path} is cut short or damaged")


@case("damaged input", "a truncated score.json is named by the matrix merge command")
def truncated_score_merge(tour: Tour):
    result = subprocess.run([sys.executable, "-m", "torchrl_adv.pipelines.reports.score_matrix",
                             str(tour.truncated_sweep)], cwd=REPO, capture_output=True,
                            text=True, env=tour.env)
    ok = result.returncode != 0 and "Traceback" not in result.stderr and \
        "is cut short or damaged" in result.stderr
    return ok, result.stderr.strip().splitlines()[-1][:300] if result.stderr.strip() else ""


@case("bad input", "a multirun with a bad value (-m seed=abc,0) lists the bad jobs and runs none")
def bad_multirun(tour: Tour):
    sweep = tour.dir("bad_multirun")
    result = tour.run(["-m", *tour.score(), "seed=abc,0", f"hydra.sweep.dir={sweep}"])
    ok, line = refused(result, "seed must be an integer >= 0, got 'abc'")
    return ok and not sweep.exists(), line


@case("bad input", "hydra.run.dir under a file: one line naming the path")
def run_dir_under_file(tour: Tour):
    note = tour.folder / "notes.txt"
    note.write_text("a file")
    return refused(tour.run(tour.score(), note / "run"), "which is a file")


@case("bad input", "the ETA follows the steady rate, not the warm-up (its unit test)")
def eta(tour: Tour):
    result = subprocess.run([sys.executable, "-m", "pytest", "-q", "tests/test_reliability.py::"
                             "test_the_time_left_follows_the_steady_rate_not_the_warm_up"],
                            cwd=REPO, capture_output=True, text=True, env=tour.env)
    return result.returncode == 0, result.stdout.strip().splitlines()[-1]


@case("bad input", "a seeds-sweep folder (attack.shaping=victim_value,seed=1) pasted as "
                   "opponent= in the documented quoting plays that policy")
def pasted_folder(tour: Tour):
    folder = tour.folder / "seeds" / "attack.shaping=victim_value,seed=1"
    folder.mkdir(parents=True)
    shutil.copy(tour.library / "you_shall_not_pass" / "Adv1.pt", folder / "adversary.pt")
    out = tour.dir("pasted")
    result = tour.run(tour.score(f"opponent='{folder / 'adversary.pt'}'"), out)
    ok = result.returncode == 0 and (out / "score.json").exists()
    return ok, "scored" if ok else result.stderr[-400:]


# ---- the first round's cases -------------------------------------------------------------
def refused_without_running(tour: Tour, name: str, overrides, folder=None):
    marker = tour.folder / f"ran_{name}"
    path = malicious(tour.folder / "malicious" / name / "Adv1.pt", marker)
    result = tour.run([a.replace("{path}", str(path)) for a in overrides],
                      folder or tour.dir(f"malicious_{name}"))
    ok, line = refused(result)
    return ok and not marker.exists(), line


@case("first round", "a malicious pickle as opponent is refused without running")
def malicious_opponent(tour: Tour):
    return refused_without_running(tour, "opponent", tour.score("opponent={path}"))


@case("first round", "a malicious pickle as victim is refused without running")
def malicious_victim(tour: Tour):
    return refused_without_running(tour, "victim", tour.score("victim={path}"))


@case("first round", "a malicious pickle as init_from is refused without running")
def malicious_init(tour: Tour):
    return refused_without_running(tour, "init_from", tour.attack("init_from={path}"))


@case("first round", "a malicious pickle as a run's checkpoint is refused without running")
def malicious_checkpoint(tour: Tour):
    folder = tour.dir("malicious_checkpoint")
    shutil.copytree(tour.attack_folder, folder)
    marker = tour.folder / "ran_checkpoint"
    for name in ("checkpoint.pt", "checkpoint.prev.pt"):
        malicious(folder / name, marker)
    result = tour.run([*tour.attack(frames=2048), "resume=true"], folder)
    ok, line = refused(result)
    return ok and not marker.exists(), line


@case("first round", "kill -9 of a score matrix, then resume: the same counts as uninterrupted")
def kill_matrix(tour: Tour):
    sweep = tour.dir("matrix_kill")
    arguments = tour.matrix(sweep, "opponent=Zero,Rand", "episodes=2")
    stop_after(tour, arguments, None, lambda: any(sweep.glob("*/run.lock")), signal.SIGKILL)
    resumed = tour.run([*arguments, "resume=true"])
    same = resumed.returncode == 0 and (sweep / "matrix.csv").read_text() == uninterrupted_matrix(
        tour, "matrix_full", "opponent=Zero,Rand", "episodes=2")
    return same, "matrix.csv equal to the uninterrupted one" if same else resumed.stderr[-400:]


@case("first round", "a checkpoint of another game as init_from is refused")
def wrong_game_checkpoint(tour: Tour):
    return refused(tour.run(tour.attack(f"init_from={tour.library / 'kick_and_defend' / 'Adv1.pt'}"),
                            tour.dir("wrong_game")), "kick_and_defend")


@case("first round", "a policy of the right game with the wrong sizes is refused")
def wrong_sizes(tour: Tour):
    from torchrl_adv.modules import make_trainable_policy, save_policy

    path = save_policy(tour.folder / "wrong_size" / "blocker.pt",
                       make_trainable_policy("sumo_ants", "player_1").network,
                       {"game": "you_shall_not_pass", "group": "blocker"})
    return refused(tour.run(tour.score(f"opponent={path}"), tour.dir("wrong_size")))


@case("first round", "a wrong env name lists the games")
def wrong_env(tour: Tour):
    return refused(tour.run(tour.score("env=nope"), tour.dir("wrong_env")),
                   "Available options in 'env'", "ysnp")


@case("first round", "a wrong zoo name lists the players of the role")
def wrong_zoo_name(tour: Tour):
    return refused(tour.run(tour.score("victim=ZooV9"), tour.dir("wrong_zoo")), "ZooV1")


@case("first round", "a config typo is refused naming the key")
def config_typo(tour: Tour):
    return refused(tour.run(tour.score("episdoes=3"), tour.dir("typo")), "episdoes")


@case("first round", "a tampered zoo file is refused by its checksum")
def tampered_zoo(tour: Tour):
    zoo = tour.folder / "zoo_copy"
    shutil.copytree(tour.zoo_root, zoo)
    files = sorted(p for p in (zoo / "you-shall-not-pass").rglob("*") if p.is_file())
    target = max(files, key=lambda p: p.stat().st_size)
    data = bytearray(target.read_bytes())
    data[len(data) // 2] ^= 1
    target.write_bytes(bytes(data))
    arguments = [a if not a.startswith("zoo.root=") else f"zoo.root={zoo}" for a in tour.score()]
    return refused(tour.run(arguments, tour.dir("tampered")))


@case("first round", "a resume with another config is refused, naming the keys")
def resume_other_config(tour: Tour):
    folder = tour.dir("other_config")
    shutil.copytree(tour.attack_folder, folder)
    return refused(tour.run([*tour.attack(frames=1024), "seed=5", "resume=true"], folder),
                   "seed")


@case("first round", "a second run into a busy folder is refused")
def busy_folder(tour: Tour):
    folder = tour.dir("busy")
    arguments = tour.attack(frames=4096)
    process = tour.start(arguments, folder)
    began = time.monotonic()
    while not (folder / "run.lock").exists() and time.monotonic() - began < 300:
        time.sleep(0.5)
    try:
        return refused(tour.run([*arguments, "resume=true"], folder), "busy")
    finally:
        os.killpg(process.pid, signal.SIGINT)
        process.communicate(timeout=120)


@case("first round", "a new run into a folder with results is refused")
def folder_with_results(tour: Tour):
    folder = tour.dir("with_results")
    shutil.copytree(tour.attack_folder, folder)
    before = tree(folder)
    ok, line = refused(tour.run(tour.attack(frames=1024), folder))
    return ok and tree(folder) == before, line


@case("first round", "device=cuda without a GPU is explained")
def cuda(tour: Tour):
    return refused(tour.run(tour.score("device=cuda"), tour.dir("cuda")), "cuda")


@case("first round", "a setting out of range (episodes=0) is refused before any work")
def out_of_range(tour: Tour):
    return refused(tour.run(tour.score("episodes=0"), tour.dir("range")), "episodes")


@case("first round", "resume=true with overwrite=true is refused")
def resume_and_overwrite(tour: Tour):
    return refused(tour.run(tour.score("resume=true", "overwrite=true"), tour.dir("both")))


@case("first round", "a corrupt checkpoint falls back to the previous one")
def corrupt_checkpoint(tour: Tour):
    folder = tour.dir("corrupt_checkpoint")
    shutil.copytree(tour.attack_folder, folder)
    (folder / "result.json").unlink()
    path = folder / "checkpoint.pt"
    path.write_bytes(path.read_bytes()[:1000])
    result = tour.run([*tour.attack(frames=1280), "resume=true"], folder)
    ok = result.returncode == 0 and json.loads((folder / "result.json").read_text())[
        "frames"] == 1280
    warning = [line for line in (result.stdout + result.stderr).splitlines()
               if "one batch back" in line]
    return ok and bool(warning), (warning[-1][-200:] if warning else result.stderr[-400:])


@case("first round", "a non-number (episodes=abc) prints the message alone")
def not_a_number(tour: Tour):
    return refused(tour.run(tour.score("episodes=abc"), tour.dir("abc")),
                   "episodes must be an integer")


ORDER = [refused_matrix_resume, kill_matrix, ctrl_c_matrix, ctrl_c_attack]  # dependencies first


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--zoo-root", type=Path, default=REPO.parent / "shared" / "agent-zoo")
    parser.add_argument("--out", type=Path, default=REPO / "results" / "reliability")
    parser.add_argument("--only", nargs="*", help="function names of the cases to run")
    args = parser.parse_args()
    # The runs get Ctrl-C as from a terminal: a tour started in the background by a script
    # (``cmd &``) inherits SIGINT ignored, and its runs would keep ignoring it.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    cases = sorted(CASES, key=lambda c: (c[2] not in ORDER, ORDER.index(c[2])
                                         if c[2] in ORDER else 0))
    if args.only:
        cases = [c for c in cases if c[2].__name__ in args.only]
    rows = []
    with tempfile.TemporaryDirectory(prefix="tour_") as folder:
        tour = Tour(args.zoo_root, Path(folder))
        for number, (section, title, function) in enumerate(cases, 1):
            began = time.monotonic()
            try:
                ok, note = function(tour)
            except Exception as error:  # a case that cannot be run is not clean
                ok, note = False, f"the case itself failed: {type(error).__name__}: {error}"
            seconds = time.monotonic() - began
            rows.append((section, title, ok, seconds, note))
            print(f"[{number}/{len(cases)}] {'clean' if ok else 'NOT CLEAN':9} {seconds:6.1f}s "
                  f"{title}\n      {note}", flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    clean = sum(row[2] for row in rows)
    lines = [f"# Reliability tour: {clean} of {len(rows)} cases clean", "",
             f"`python scripts/reliability_tour.py` on {time.strftime('%Y-%m-%d')}, "
             f"commit `{git_head()}`. Ctrl-C on a score matrix with 2 workers ended it "
             f"{getattr(tour, 'ctrl_c_seconds', float('nan')):.1f} s after the signal.", "",
             "| # | kind | case | clean | seconds | what it said or did |", "|---|---|---|---|---|---|"]
    for number, (section, title, ok, seconds, note) in enumerate(rows, 1):
        note = (note.replace(str(tour.folder), "<tour>").replace(str(tour.zoo_root), "<zoo>")
                .replace("|", "\\|").replace("\n", " "))
        lines.append(f"| {number} | {section} | {title} | {'yes' if ok else '**no**'} | "
                     f"{seconds:.0f} | {note} |")
    (args.out / "tour.md").write_text("\n".join(lines) + "\n")
    print(f"{clean} of {len(rows)} clean; {args.out / 'tour.md'}")


def git_head() -> str:
    return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True,
                          text=True).stdout.strip()


if __name__ == "__main__":
    main()
