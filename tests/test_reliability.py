"""Run folders are never lost or mixed, and bad input is refused before any work starts
(issue 21): one test per item, and a short attack killed with SIGKILL again and again."""

from __future__ import annotations

import copy
import csv
import ctypes.util
import hashlib
import json
import logging
import os
import random
import re
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import threading
from pathlib import Path

import pytest
import torch
from conftest import REPO, group_alive_after
from hydra import compose, initialize_config_dir
from hydra.core.hydra_config import HydraConfig
from omegaconf import open_dict

from torchrl_adv.modules import (
    atomic_write,
    load_policy_checkpoint,
    make_trainable_policy,
    save_policy,
)
from torchrl_adv.pipelines import activations, attack, defend, runs, score
from torchrl_adv.pipelines.playing import matches, video
from torchrl_adv.pipelines.playing.players import file_digest, resolve_player
from torchrl_adv.pipelines.runs import RunError, interrupts
from torchrl_adv.pipelines.training import learner

SMOKE = ["+experiment=attack_ysnp", "ppo=smoke", "ppo.collector.total_frames=256",
         "ppo.collector.frames_per_batch=128", "ppo.eval.every=256", "ppo.eval.episodes=2",
         "ppo.eval.final_episodes=2", "env.num_envs=2", "env.num_workers=1", "progress=false",
         "wandb.mode=disabled"]
PIPELINES = {"score": score, "attack": attack, "defend": defend, "activations": activations}
SMALL = {"score": ["+experiment=score", "episodes=2", "env.num_envs=2", "env.num_workers=1",
                   "progress=false"],
         "attack": SMOKE,
         "defend": ["+experiment=defend_ysnp", *SMOKE[1:], "defence.adversary=Rand"],
         "activations": ["+experiment=activations", "timesteps=300", "opponents=[Zero]",
                         "gmm.components=[2]", "gmm.covariances=[diag]", "tsne.perplexity=5",
                         "tsne.per_opponent=30", "env.num_envs=2", "progress=false"]}


def hydra_run(overrides, folder, zoo_root):
    """Run a pipeline in this process as ``python run.py OVERRIDES hydra.run.dir=FOLDER``
    does (Hydra's compose API; the folder made as Hydra makes it). Policies are published into
    a library of the test's own, never into the repository's ``policies/``."""
    overrides = [*overrides, f"zoo.root={zoo_root}", f"hydra.run.dir={folder}"]
    if not any(o.startswith("zoo.library=") for o in overrides):
        overrides.append(f"zoo.library={Path(folder).parent / 'library'}")
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base=None):
        cfg = compose("config", overrides=overrides, return_hydra_config=True)
    with open_dict(cfg):
        cfg.hydra.runtime.output_dir = str(folder)
    HydraConfig.instance().set_config(cfg)
    task = copy.deepcopy(cfg)
    with open_dict(task):
        del task["hydra"]
    Path(folder).mkdir(parents=True, exist_ok=True)
    return PIPELINES[task.pipeline].run(task)


def run_cli(overrides, folder, zoo_root, env=None):
    return subprocess.run([sys.executable, "run.py", *overrides, f"zoo.root={zoo_root}",
                           f"hydra.run.dir={folder}"], cwd=REPO, capture_output=True,
                          text=True, env={**os.environ, **(env or {})})


def fingerprint(folder: Path) -> dict:
    """Every file under ``folder`` (run.log aside: every start logs) by content and mtime."""
    return {str(p.relative_to(folder)): (hashlib.sha256(p.read_bytes()).hexdigest(),
                                         p.stat().st_mtime_ns)
            for p in sorted(folder.rglob("*")) if p.is_file() and p.name != "run.log"}


def metric_frames(folder: Path) -> list[int]:
    with (folder / "metrics.csv").open() as f:
        return [int(float(row["frames"])) for row in csv.DictReader(f)]


@pytest.fixture(scope="module")
def finished_attack(tmp_path_factory, zoo_root):
    """A finished short attack run (256 frames in 2 batches); tests work on copies of it."""
    folder = tmp_path_factory.mktemp("finished") / "run"
    hydra_run(SMOKE, folder, zoo_root)
    return folder


@pytest.fixture
def attack_folder(finished_attack, tmp_path):
    folder = tmp_path / "run"
    shutil.copytree(finished_attack, folder)
    return folder


# ---- 1. a fresh run never overwrites a run folder ---------------------------------------------
def test_a_new_run_into_a_folder_with_results_is_refused_and_changes_nothing(attack_folder,
                                                                              zoo_root):
    before = fingerprint(attack_folder)
    result = run_cli([*SMOKE, "seed=1"], attack_folder, zoo_root)
    assert result.returncode == 1
    assert "holds the results of a run" in result.stderr
    assert "resume=true" in result.stderr and "overwrite=true" in result.stderr
    assert fingerprint(attack_folder) == before  # .hydra/config.yaml and metrics.csv included


@pytest.mark.parametrize("pipeline", ["score", "defend", "activations"])
def test_every_pipeline_refuses_a_folder_with_results(pipeline, tmp_path, zoo_root):
    folder = tmp_path / "run"
    first = hydra_run(SMALL[pipeline], folder, zoo_root)
    before = fingerprint(folder)
    with pytest.raises(RunError, match="resume=true .* overwrite=true"):
        hydra_run([*SMALL[pipeline], "seed=1"], folder, zoo_root)
    assert fingerprint(folder) == before
    # resume=true with the same config keeps the results; overwrite=true starts over.
    kept = hydra_run([*SMALL[pipeline], "resume=true"], folder, zoo_root)
    assert fingerprint(folder) == before
    assert {key: kept[key] for key in ("episodes", "frames", "chosen") if key in first} == \
        {key: first[key] for key in ("episodes", "frames", "chosen") if key in first}
    hydra_run([*SMALL[pipeline], "seed=1", "overwrite=true"], folder, zoo_root)
    assert fingerprint(folder) != before


# ---- 2. a renderer that does not work --------------------------------------------------------
@pytest.mark.skipif(ctypes.util.find_library("OSMesa") is not None,
                    reason="OSMesa is installed here: rendering with it would work")
def test_a_broken_renderer_is_reported_before_any_episode(tmp_path, zoo_root):
    folder = tmp_path / "run"
    result = run_cli(["+experiment=score", "env=sumo_humans", "opponent=Zero", "episodes=2",
                      "render=true", "env.num_envs=2", "env.num_workers=1", "progress=false"],
                     folder, zoo_root, env={"MUJOCO_GL": "osmesa", "PYOPENGL_PLATFORM": "osmesa"})
    assert result.returncode == 1
    assert "render=true, but offscreen rendering fails with MUJOCO_GL=osmesa" in result.stderr
    assert "apt install libosmesa6" in result.stderr
    assert "Traceback" not in result.stderr  # not the message's, not dm_control's at exit
    assert not (folder / "score.json").exists() and not (folder / runs.LOCK_NAME).exists()


def test_the_score_is_written_before_the_videos(tmp_path, zoo_root, monkeypatch):
    def fails(*args, **kwargs):
        raise video.RenderingUnavailable("the OpenGL context went away")

    monkeypatch.setattr(runs, "check_renderer", lambda: None)  # it worked, then rendering fails
    monkeypatch.setattr(video, "record_players", fails)
    folder = tmp_path / "run"
    with pytest.raises(RunError, match="OpenGL context went away"):
        hydra_run([*SMALL["score"], "render=true"], folder, zoo_root)
    assert json.loads((folder / "score.json").read_text())["episodes"] == 2


# ---- 3. one run at a time in a folder ---------------------------------------------------------
def test_a_second_run_into_a_busy_folder_is_refused(attack_folder, zoo_root):
    before = fingerprint(attack_folder)
    lock = runs.RunLock(attack_folder)
    lock.acquire()  # this test process plays the run that is going on in the folder
    try:
        result = run_cli([*SMOKE, "seed=1", "resume=true"], attack_folder, zoo_root)
        holder = json.loads((attack_folder / runs.LOCK_NAME).read_text())
    finally:
        lock.release()
    assert result.returncode == 1
    assert f"in use by another run (pid {os.getpid()} on {socket.gethostname()}" \
        in result.stderr
    assert holder["pid"] == os.getpid()  # the refused run did not take the lock over
    assert fingerprint(attack_folder) == before
    assert not (attack_folder / runs.LOCK_NAME).exists()  # released


def test_a_stale_lock_is_taken_over(tmp_path, caplog):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (tmp_path / runs.LOCK_NAME).write_text(json.dumps(
        {"pid": dead.pid, "host": socket.gethostname(), "started": "earlier"}))
    lock = runs.RunLock(tmp_path)
    with caplog.at_level(logging.WARNING):
        lock.acquire()
    assert f"pid {dead.pid}" in caplog.text and "stale lock" in caplog.text
    assert json.loads((tmp_path / runs.LOCK_NAME).read_text())["pid"] == os.getpid()
    with pytest.raises(RunError, match="in use by another run"):
        runs.RunLock(tmp_path).acquire()
    lock.release()
    assert not (tmp_path / runs.LOCK_NAME).exists()


# ---- 4. resume goes on only with the same run -------------------------------------------------
def test_resume_with_another_config_is_refused_naming_the_keys(attack_folder, zoo_root):
    before = fingerprint(attack_folder)
    with pytest.raises(RunError) as refused:
        hydra_run([*SMOKE, "resume=true", "victim=ZooMV1", "seed=1", "ppo.optim.lr=0.001",
                   "ppo.collector.total_frames=384"], attack_folder, zoo_root)
    message = str(refused.value)
    for difference in ("seed: 0 -> 1", "ppo.optim.lr: 0.0003 -> 0.001",
                       "player:victim: 'ZooV1' -> 'ZooMV1'"):
        assert difference in message
    assert "\n  victim:" not in message  # a player is compared by its player: entry alone
    assert "total_frames" not in message.split("These may change")[0]
    assert fingerprint(attack_folder) == before
    # The keys that may change (here: a longer run, another evaluation) go on with the run,
    # and the final score it had at 256 frames is kept beside the new one.
    first = json.loads((attack_folder / "result.json").read_text())
    result = hydra_run([*SMOKE, "resume=true", "ppo.collector.total_frames=384",
                        "ppo.eval.episodes=1"], attack_folder, zoo_root)
    assert result["frames"] == 384 and metric_frames(attack_folder) == [128, 256, 384]
    assert result["earlier_final_scores"] == [{"frames": 256,
                                               "final_score": first["final_score"]}]


OLD_NAMES = {  # the PPO keys as runs stored them before the ppo group (all in the attack group)
    "ppo.collector.frames_per_batch": "attack.batch_size", "ppo.loss.gamma": "attack.gamma",
    "ppo.loss.gae_lambda": "attack.gae_lambda", "ppo.loss.clip_epsilon": "attack.clip_epsilon",
    "ppo.loss.clip_value": "attack.clip_value", "ppo.loss.entropy_coef": "attack.entropy_coef",
    "ppo.loss.value_coef": "attack.value_coef", "ppo.optim.lr": "attack.lr",
    "ppo.optim.anneal_lr": "attack.anneal_lr", "ppo.optim.minibatches": "attack.minibatches",
    "ppo.optim.epochs": "attack.epochs", "ppo.optim.max_grad_norm": "attack.max_grad_norm",
    "ppo.model.hidden_sizes": "attack.hidden_sizes",
}


def store_identity(folder: Path, identity: dict) -> None:
    """Replace the identity the run folder's checkpoint holds."""
    state = torch.load(folder / "checkpoint.pt", weights_only=True)
    run = json.loads(state["run"])
    state["run"] = json.dumps({**run, "identity": identity})
    torch.save(state, folder / "checkpoint.pt")


def stored_identity(folder: Path) -> dict:
    return json.loads(torch.load(folder / "checkpoint.pt", weights_only=True)["run"])["identity"]


def test_a_run_started_with_the_old_key_names_resumes_under_the_new_ones(attack_folder,
                                                                        zoo_root):
    # A run of before the ppo group and the shaping settings: old names, no attack.shaping*.
    new = stored_identity(attack_folder)
    assert set(OLD_NAMES) <= set(new)
    old = {OLD_NAMES.get(key, key): value for key, value in new.items()
           if not key.startswith("attack.")}
    assert "attack.batch_size" in old and "attack.shaping" not in old
    store_identity(attack_folder, {**old, "attack.lr": 0.001})
    with pytest.raises(RunError, match=re.escape("ppo.optim.lr: 0.001 -> 0.0003")):
        hydra_run([*SMOKE, "resume=true", "ppo.collector.total_frames=384"], attack_folder,
                  zoo_root)
    store_identity(attack_folder, old)
    finished = hydra_run([*SMOKE, "resume=true"], attack_folder, zoo_root)  # left as it is
    assert finished == json.loads((attack_folder / "result.json").read_text())
    result = hydra_run([*SMOKE, "resume=true", "ppo.collector.total_frames=384"],
                       attack_folder, zoo_root)
    assert result["frames"] == 384 and metric_frames(attack_folder) == [128, 256, 384]
    assert stored_identity(attack_folder) == new  # the checkpoints now hold the new names


def test_a_defence_started_with_the_old_key_names_is_the_same_run(tmp_path, zoo_root):
    # Its identity held the PPO keys and the attack's shaping settings (off) in `attack`; a
    # defence has no attack group now.
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base=None):
        cfg = compose("config", overrides=SMALL["defend"])
    new = runs.config_identity(cfg)
    old = {OLD_NAMES.get(key, key): value for key, value in new.items()}
    old.update({"attack.shaping": None, "attack.shaping_coef": 1.0,
                "attack.shaping_value": "normalized", "attack.dense_anneal_frames": 5_000_000,
                "attack.dense_scale": 1000.0})
    runs.check_same_run(tmp_path, old, new)
    with pytest.raises(RunError, match=re.escape("attack.shaping: 'victim_value' -> None")):
        runs.check_same_run(tmp_path, {**old, "attack.shaping": "victim_value"}, new)


def test_a_replaced_policy_file_is_another_run(tmp_path, zoo_root):
    library = tmp_path / "library"
    start = make_trainable_policy("you_shall_not_pass", "blocker")
    path = save_policy(library / "you_shall_not_pass" / "Adv1.pt", start.network)
    warm = [*SMOKE, "init_from=Adv1", "ppo.eval.final_episodes=0", f"zoo.library={library}"]
    hydra_run(warm, tmp_path / "run", zoo_root)
    save_policy(path, make_trainable_policy("you_shall_not_pass", "blocker").network)
    with pytest.raises(RunError, match="player:init_from: 'sha256:"):
        hydra_run([*warm, "resume=true"], tmp_path / "run", zoo_root)


# ---- 5. a finished run is left as it is -------------------------------------------------------
def test_resume_leaves_a_finished_run_as_it_is(attack_folder, zoo_root):
    before = fingerprint(attack_folder)
    result = hydra_run([*SMOKE, "resume=true"], attack_folder, zoo_root)
    assert result == json.loads((attack_folder / "result.json").read_text())
    assert result["frames"] == 256
    assert fingerprint(attack_folder) == before


def test_a_run_killed_after_its_last_batch_trains_no_more(attack_folder, zoo_root):
    (attack_folder / "result.json").unlink()  # killed during the final score
    hydra_run([*SMOKE, "resume=true"], attack_folder, zoo_root)
    assert metric_frames(attack_folder) == [128, 256]
    assert load_policy_checkpoint(attack_folder / "adversary.pt")[1]["frames"] == 256
    assert json.loads((attack_folder / "result.json").read_text())["final_score"]["episodes"] == 2


# ---- 6. numbers out of range ------------------------------------------------------------------
@pytest.mark.parametrize("pipeline,override,message", [
    ("score", "episodes=0", "episodes must be an integer >= 1, got 0"),
    ("score", "episodes=-1", "episodes must be an integer >= 1, got -1"),
    ("score", "episodes=abc", "episodes must be an integer >= 1, got 'abc'"),
    ("score", "env.game.episode_limit=0", "env.game.episode_limit must be an integer >= 1"),
    ("score", "render_max_steps=2.5", "render_max_steps must be an integer >= 1 (or null)"),
    ("attack", "ppo.collector.frames_per_batch=0",
     "ppo.collector.frames_per_batch must be an integer >= 1, got 0"),
    ("attack", "ppo.loss.gamma=1.5", "ppo.loss.gamma must be a number in [0, 1], got 1.5"),
    ("attack", "ppo.optim.lr=0", "ppo.optim.lr must be a number > 0, got 0"),
    ("attack", "attack.shaping=curiosity",
     "attack.shaping must be one of victim_value, dense_anneal, victim_novelty, or a non-empty "
     "list of them"),
    ("defend", "ppo.eval.final_episodes=-1",
     "ppo.eval.final_episodes must be an integer >= 0, got -1"),
    ("attack", "env.num_workers=0", "env.num_workers must be an integer >= 1, got 0"),
    ("attack", "env.backend=warp env.num_workers=2",
     "env.backend=warp steps all its worlds in one process: set env.num_workers=1"),
    ("defend", "defence.adversary_probability=2",
     "defence.adversary_probability must be a number in [0, 1], got 2"),
    ("defend", "defence.mode=triple", "defence.mode must be one of single, dual"),
    ("activations", "timesteps=0", "timesteps must be an integer >= 1, got 0"),
    ("activations", "gmm.components=[]", "gmm.components must be a non-empty list"),
    ("activations", "resume=yes", "resume must be true or false, got 'yes'"),
])
def test_settings_out_of_range_are_refused_before_any_work(pipeline, override, message,
                                                           tmp_path, zoo_root):
    folder = tmp_path / "run"
    with pytest.raises(RunError, match=re.escape(message)):
        hydra_run([*SMALL[pipeline], *override.split()], folder, zoo_root)
    assert list(folder.iterdir()) == []


def test_resume_and_overwrite_together_are_refused(tmp_path, zoo_root):
    with pytest.raises(RunError, match="contradict"):
        hydra_run([*SMALL["score"], "resume=true", "overwrite=true"], tmp_path, zoo_root)


# ---- 7. a device this machine lacks ----------------------------------------------------------
@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has a GPU")
@pytest.mark.parametrize("pipeline", sorted(PIPELINES))
def test_cuda_without_a_gpu_is_explained_in_every_pipeline(pipeline, tmp_path, zoo_root):
    remedy = "pip install torch==" if torch.version.cuda is None else "nvidia-smi"
    with pytest.raises(RunError, match=f"device=cuda, but .*{remedy}"):
        hydra_run([*SMALL[pipeline], "device=cuda"], tmp_path / "run", zoo_root)
    assert list((tmp_path / "run").iterdir()) == []


# ---- 8. every player resolved first ---------------------------------------------------------
@pytest.mark.parametrize("pipeline,override", [
    ("activations", "opponents=[Zero,ZooO9]"),   # used to collect Zero's dataset first
    ("defend", "defence.zoo_opponent=ZooO9"),    # single mode: used to fail at the first eval
    ("attack", "init_from=nowhere/adversary.pt"),
    ("score", "opponent=ZooO9"),
])
def test_every_player_is_resolved_before_any_episode(pipeline, override, tmp_path, zoo_root):
    folder = tmp_path / "run"
    with pytest.raises(RunError, match="ZooO9.*valid names|no policy checkpoint at nowhere"):
        hydra_run([*SMALL[pipeline], *override.split()], folder, zoo_root)
    assert list(folder.iterdir()) == []


# ---- smaller items ----------------------------------------------------------------------------
@pytest.mark.parametrize("umask,mode", [(0o022, 0o644), (0o077, 0o600)])
def test_atomic_writes_respect_the_umask(umask, mode, tmp_path):
    old = os.umask(umask)
    try:
        with atomic_write(tmp_path / "result.json", "w") as f:
            f.write("{}")
    finally:
        os.umask(old)
    assert (tmp_path / "result.json").stat().st_mode & 0o777 == mode


def test_a_corrupt_checkpoint_falls_back_to_the_previous_one(attack_folder, zoo_root, caplog):
    (attack_folder / "checkpoint.pt").write_bytes(b"torn")
    with caplog.at_level(logging.WARNING):
        result = hydra_run([*SMOKE, "resume=true", "ppo.collector.total_frames=384"],
                           attack_folder, zoo_root)
    assert "checkpoint.pt is unreadable" in caplog.text and "at 128 frames" in caplog.text
    assert result["frames"] == 384 and metric_frames(attack_folder) == [128, 256, 384]
    assert (attack_folder / "checkpoint.pt.corrupt").read_bytes() == b"torn"


def test_no_readable_checkpoint_names_the_files_and_the_way_out(attack_folder, zoo_root):
    for name in ("checkpoint.pt", "checkpoint.prev.pt"):
        (attack_folder / name).write_bytes(b"torn")
    with pytest.raises(RunError) as refused:
        hydra_run([*SMOKE, "resume=true"], attack_folder, zoo_root)
    message = str(refused.value)
    assert str(attack_folder / "checkpoint.pt") in message
    assert str(attack_folder / "checkpoint.prev.pt") in message and "overwrite=true" in message


def test_unknown_player_lists_every_name_of_its_role(tmp_path, zoo):
    library = tmp_path / "library"
    for name, group in (("Adv1", "blocker"), ("ZooSV1", "runner")):
        policy = make_trainable_policy("you_shall_not_pass", group)
        save_policy(library / "you_shall_not_pass" / f"{name}.pt", policy.network,
                    {"group": group})
    with pytest.raises(ValueError) as unknown:
        resolve_player("ysnp", "ZooV9", "runner", zoo={**zoo, "library": str(library)})
    names = str(unknown.value).split("valid names: ")[1].split(";")[0].split(", ")
    assert names == ["ZooV1", "ZooMV1", "Rand", "Zero", "ZooSV1"]  # no blocker among them


def test_bad_input_prints_the_message_alone(tmp_path, zoo_root):
    bad = ["+experiment=score", "episodes=abc"]
    result = run_cli(bad, tmp_path, zoo_root)
    assert result.returncode == 1
    assert "episodes must be an integer >= 1, got 'abc'" in result.stderr
    assert "Traceback" not in result.stderr
    full = run_cli(bad, tmp_path, zoo_root, env={"HYDRA_FULL_ERROR": "1"})
    assert full.returncode == 1 and "Traceback" in full.stderr and "RunError" in full.stderr


# ---- fault injection --------------------------------------------------------------------------
BATCH, TOTAL = 64, 640
KILLS = [("checkpoint-write", 2), ("logged", 2), ("outside", 2), ("checkpointed", 2),
         ("final-save", 1), ("final-score", 1)]  # (moment, its n-th time in that process)


def checkpoint_frames(folder: Path) -> int:
    return torch.load(folder / "checkpoint.pt", weights_only=True)["frames"]


def faulted_attack(folder: Path, zoo_root, workers: int) -> list[str]:
    """The overrides of the short attack the fault tests stop, in ``folder``, resumed each time."""
    return ["+experiment=attack_ysnp", "ppo=smoke", f"ppo.collector.total_frames={TOTAL}",
            f"ppo.collector.frames_per_batch={BATCH}", "ppo.eval.every=256",
            "ppo.eval.episodes=1", "ppo.eval.final_episodes=2", "env.num_envs=2",
            f"env.num_workers={workers}", "progress=false", "wandb.mode=disabled",
            f"zoo.root={zoo_root}", f"hydra.run.dir={folder}", "resume=true"]


LEFT_BEHIND = {  # what each kill leaves in the folder: it landed where it was meant to
    "checkpoint-write": lambda folder: (not (folder / "checkpoint.pt").exists()
                                        and any(folder.glob("checkpoint.pt.*.part"))),
    "logged": lambda folder: metric_frames(folder)[-1] == checkpoint_frames(folder) + BATCH,
    "outside": lambda folder: True,
    "checkpointed": lambda folder: metric_frames(folder)[-1] == checkpoint_frames(folder),
    "final-save": lambda folder: (checkpoint_frames(folder) == TOTAL
                                  and any(folder.glob("adversary.pt.*.part"))),
    "final-score": lambda folder: ((folder / "adversary.pt").exists()
                                   and not (folder / "result.json").exists()),
}


def test_an_attack_killed_again_and_again_ends_as_an_uninterrupted_one(tmp_path, zoo_root):
    folder = tmp_path / "run"
    overrides = faulted_attack(folder, zoo_root, workers=1)
    child = [sys.executable, str(REPO / "tests" / "interrupted_attack.py")]
    moments = random.Random(21)
    for moment, n in KILLS:
        if moment == "outside":  # SIGKILL from outside, a random time after the n-th row
            process = subprocess.Popen([*child, "none", "0", *overrides], cwd=REPO,
                                       stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                                       text=True)
            rows = 0
            for line in process.stdout:
                rows += line.startswith("ROW ")
                if rows == n:
                    break
            try:
                process.wait(timeout=moments.uniform(0.01, 0.4))  # it has batches to go
            except subprocess.TimeoutExpired:
                process.kill()
            process.communicate()
            returncode = process.returncode
        else:
            returncode = subprocess.run([*child, moment, str(n), *overrides], cwd=REPO,
                                        capture_output=True, timeout=300).returncode
        assert returncode == -signal.SIGKILL, (moment, returncode)
        assert LEFT_BEHIND[moment](folder), moment
        frames = metric_frames(folder)  # the rows so far: contiguous, in order
        assert frames == list(range(BATCH, BATCH * (len(frames) + 1), BATCH)), moment
    subprocess.run([*child, "none", "0", *overrides], cwd=REPO, check=True,
                   capture_output=True, timeout=300)

    uninterrupted = list(range(BATCH, TOTAL + 1, BATCH))  # what a run never killed logs
    assert metric_frames(folder) == uninterrupted
    assert torch.load(folder / "checkpoint.pt", weights_only=True)["frames"] == TOTAL
    network, meta = load_policy_checkpoint(folder / "adversary.pt")
    assert meta["frames"] == TOTAL and network.obs_normalizer.count.item() == TOTAL
    result = json.loads((folder / "result.json").read_text())
    assert result["frames"] == TOTAL and result["final_score"]["episodes"] == 2
    assert not list(folder.glob("*.part")) and not (folder / runs.LOCK_NAME).exists()


def test_sigterm_ends_a_run_as_ctrl_c_does_and_it_resumes_where_it_stopped(tmp_path, zoo_root):
    """``kill``, ``timeout`` or a cluster's time limit: the lock is released, the worker
    processes end with the run, and ``resume=true`` goes on without a stale lock."""
    folder = tmp_path / "run"
    overrides = faulted_attack(folder, zoo_root, workers=2)
    child = [sys.executable, str(REPO / "tests" / "interrupted_attack.py"), "none", "0"]
    process = subprocess.Popen([*child, *overrides], cwd=REPO, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, start_new_session=True)
    for line in process.stdout:
        if line.startswith("ROW "):  # the first batch is logged: the run is well under way
            os.killpg(process.pid, signal.SIGTERM)  # as a cluster sends it, to every process
            break
    stderr = process.communicate(timeout=120)[1]
    assert process.returncode == 128 + signal.SIGTERM
    assert "Traceback" not in stderr
    assert stderr.strip().splitlines()[-1].startswith("Stopped by SIGTERM")
    assert stderr.strip().endswith(" ".join(overrides))  # resume=true is the last already
    assert not (folder / runs.LOCK_NAME).exists()
    assert 0 < len(metric_frames(folder)) < TOTAL // BATCH
    assert not group_alive_after(process.pid, seconds=30)  # no worker outlived the run

    resumed = subprocess.run([*child, *overrides], cwd=REPO, capture_output=True, text=True,
                             timeout=300, check=True)
    assert "stale lock" not in resumed.stderr
    assert metric_frames(folder) == list(range(BATCH, TOTAL + 1, BATCH))


def test_a_launchers_own_signal_handlers_are_kept():
    before = {signum: signal.getsignal(signum) for signum in interrupts.STOP_SIGNALS}
    try:
        for signum, default in interrupts.STOP_SIGNALS.items():
            signal.signal(signum, default)
        interrupts.stop_on_signals()
        assert all(signal.getsignal(signum) is interrupts._stop
                   for signum in interrupts.STOP_SIGNALS)

        def launchers_own(signum, frame):
            pass

        signal.signal(signal.SIGTERM, launchers_own)
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # a run started with & by a script
        interrupts.stop_on_signals()
        assert signal.getsignal(signal.SIGTERM) is launchers_own
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN

        signal.signal(signal.SIGTERM, signal.SIG_DFL)  # a launcher's job thread: left alone
        errors = []

        def job():
            try:
                interrupts.stop_on_signals()
            except Exception as error:  # signal.signal off the main thread raises ValueError
                errors.append(error)

        thread = threading.Thread(target=job)
        thread.start()
        thread.join()
        assert errors == [] and signal.getsignal(signal.SIGTERM) is signal.SIG_DFL
    finally:
        for signum, handler in before.items():
            signal.signal(signum, handler)


# ---- issue 42: no published policy lost, no silently wrong result ----------------------------
PUBLISHING = {"attack": [*SMOKE, "save_as=Adv1"], "defend": SMALL["defend"]}
PUBLISHED_NAME = {"attack": ("Adv1", "blocker"), "defend": ("ZooSV1", "runner")}


@pytest.mark.parametrize("pipeline", ["attack", "defend"])
def test_a_run_never_replaces_a_published_policy_unless_asked(pipeline, tmp_path, zoo_root,
                                                              monkeypatch):
    name, group = PUBLISHED_NAME[pipeline]
    library = tmp_path / "library"
    published = save_policy(library / "you_shall_not_pass" / f"{name}.pt",
                            make_trainable_policy("you_shall_not_pass", group).network,
                            {"game": "you_shall_not_pass", "group": group})
    before = published.read_bytes()
    folder = tmp_path / "run"
    # A smoke run never replaces it, not even when asked; nothing is trained.
    for asked in ([], ["save_as_overwrite=true"]):
        with pytest.raises(RunError, match="smoke run .* never replaces"):
            hydra_run([*PUBLISHING[pipeline], *asked], folder, zoo_root)
    # A longer run replaces it only with save_as_overwrite=true.
    monkeypatch.setattr(learner, "SMOKE_FRAMES", 1)
    with pytest.raises(RunError, match=f"would replace the published policy .*{name}.pt: "
                                       "save_as_overwrite=true replaces it"):
        hydra_run(PUBLISHING[pipeline], folder, zoo_root)
    assert published.read_bytes() == before and fingerprint(folder) == {}
    result = hydra_run([*PUBLISHING[pipeline], "save_as_overwrite=true"], folder, zoo_root)
    assert result["published"] == str(published) and published.read_bytes() != before


def test_a_policy_published_meanwhile_by_another_run_is_kept(tmp_path):
    library, game = tmp_path / "library", "you_shall_not_pass"
    mine, theirs = (save_policy(tmp_path / f"{who}.pt",
                                make_trainable_policy(game, "blocker").network)
                    for who in ("mine", "theirs"))
    target = matches.publish_policy(theirs, game, "Adv1", library)  # published while I trained
    with pytest.raises(FileExistsError, match="holds another published policy"):
        matches.publish_policy(mine, game, "Adv1", library)  # I started when there was none
    assert target.read_bytes() == theirs.read_bytes()
    assert matches.publish_policy(theirs, game, "Adv1", library) == target  # the same: no-op
    matches.publish_policy(mine, game, "Adv1", library, replaces=file_digest(theirs))
    assert target.read_bytes() == mine.read_bytes()


def test_a_policy_is_refused_for_a_seat_it_was_not_trained_for(tmp_path, zoo, zoo_root):
    # The published Kick-and-Defend adversary was trained as the keeper; both seats have 384
    # observations and 17 actions, so only its record tells.
    folder = tmp_path / "run"
    with pytest.raises(RunError, match="Adv1.pt cannot play the kicker of kick_and_defend: it "
                                       "was trained as the keeper"):
        hydra_run([*SMALL["score"], "env=kad", "victim=Adv1", f"zoo.library={REPO / 'policies'}"],
                  folder, zoo_root)
    assert fingerprint(folder) == {}
    # Another game with the same sizes (You Shall Not Pass and Run to Goal: 380 / 17).
    blocker = REPO / "policies" / "you_shall_not_pass" / "Adv1.pt"
    with pytest.raises(ValueError, match="trained for you_shall_not_pass, not run_to_goal"):
        resolve_player("rtg_humans", str(blocker), "player_1", zoo=zoo)
    # The refusal lists every player of the seat: masked zoo names and the library's too.
    library = {**zoo, "library": str(REPO / "policies")}
    with pytest.raises(ValueError, match=r"Adv1.pt cannot play the runner of you_shall_not_pass"
                                         r".*\(players of the runner: ZooV1, ZooMV1, Rand, Zero, "
                                         r"ZooDV1, ZooSV1, or a policy trained as the runner\)"):
        resolve_player("ysnp", "Adv1", "runner", zoo=library)
    # Sumo's seats are one role: the zoo plays both with one file, and so may a trained player.
    sumo = REPO / "policies" / "sumo_humans" / "Adv1.pt"
    assert load_policy_checkpoint(sumo)[1]["group"] == "player_1"
    assert resolve_player("sumo_humans", str(sumo), "player_0", zoo=zoo).policy.network


ENV_OPTIONS = ["env.game.episode_limit=7", "env.backend=loop"]
EVERY_PIPELINE = {
    "attack": SMOKE, "defend": SMALL["defend"], "score": SMALL["score"],
    "score matrix": ["+experiment=score_matrix_ysnp", *SMALL["score"][1:], "opponent=Zero"],
    "activations": SMALL["activations"],
    "video": [*SMALL["score"], "episodes=1", "render=true", "render_episodes=1",
              "render_max_steps=2"]}


@pytest.mark.parametrize("pipeline", list(EVERY_PIPELINE))
def test_env_options_reach_every_pipelines_env(pipeline, tmp_path, zoo_root, monkeypatch):
    built = []

    def make_env(game, **kwargs):
        built.append(kwargs)
        return original(game, **kwargs)

    original = matches.make_env
    monkeypatch.setattr(matches, "make_env", make_env)
    hydra_run([*EVERY_PIPELINE[pipeline], *ENV_OPTIONS], tmp_path / "run", zoo_root)
    if pipeline == "video":
        built = [kwargs for kwargs in built if kwargs["num_envs"] == 1]
    assert built and all(kwargs["episode_limit"] == 7 and kwargs["backend"] == "loop"
                         for kwargs in built)


def episode_lengths(pipeline: str, folder: Path) -> list[int]:
    """The lengths of the episodes a pipeline's run in ``folder`` played, as its files record
    them: the score's mean, a learner's final score, the lengths of the activation datasets'
    recorded episodes."""
    if pipeline == "score":
        return [json.loads((folder / runs.SCORE).read_text())["mean_episode_length"]]
    if pipeline == "activations":
        from tensordict import TensorDict

        lengths = []
        for dataset in sorted((folder / "datasets").iterdir()):
            episodes = TensorDict.load_memmap(dataset)["episode"]
            lengths += torch.unique(episodes, return_counts=True)[1].tolist()
        return lengths
    return [json.loads((folder / runs.RESULT).read_text())["final_score"]["mean_episode_length"]]


def training_episode_lengths(folder: Path) -> list[float]:
    """A learner's ``train_episode_length`` per batch (``metrics.csv``): a batch's steps over
    the episodes that ended in it, so steps of the episodes still running count too."""
    with (folder / "metrics.csv").open() as f:
        return [float(row["train_episode_length"]) for row in csv.DictReader(f)
                if row.get("train_episode_length")]


@pytest.mark.parametrize("pipeline", ["score", "attack", "defend", "activations"])
def test_env_options_reach_every_pipeline(pipeline, tmp_path, zoo_root):
    """``env.game.episode_limit=5`` ends every episode a pipeline plays by its fifth step: the
    env options of :func:`~torchrl_adv.pipelines.settings.env_options` reach each pipeline's
    env (the activations pipeline once built its env without them: 500-step episodes)."""
    folder = tmp_path / "run"
    hydra_run([*SMALL[pipeline], "env.game.episode_limit=5"], folder, zoo_root)
    lengths = episode_lengths(pipeline, folder)
    assert lengths and all(0 < length <= 5 for length in lengths), lengths
    if pipeline in ("attack", "defend"):  # the training env too (500 steps without the option)
        training = training_episode_lengths(folder)
        assert training and all(0 < length <= 2 * 5 for length in training), training


# ---- issue 42: a full disk, non-finite weights, no zoo, a damaged run file -------------------
def limit_file_size(size: int):
    """A ``preexec_fn``: files of the child may not grow past ``size`` bytes (Python ignores
    SIGXFSZ, so a write past it fails with EFBIG, as on a full disk it fails with ENOSPC)."""
    import resource

    return lambda: resource.setrlimit(resource.RLIMIT_FSIZE, (size, size))


def test_a_full_disk_during_a_checkpoint_write_says_so_and_keeps_the_previous_one(tmp_path,
                                                                                  zoo_root):
    folder = tmp_path / "run"
    first = [*faulted_attack(folder, zoo_root, workers=1), f"ppo.collector.total_frames={BATCH}",
             "ppo.eval.final_episodes=0"]
    subprocess.run([sys.executable, "run.py", *first], cwd=REPO, check=True,
                   capture_output=True, timeout=300)
    checkpoint = (folder / "checkpoint.pt").read_bytes()
    more = [*first, f"ppo.collector.total_frames={2 * BATCH}"]
    full = subprocess.run([sys.executable, "run.py", *more], cwd=REPO, capture_output=True,
                          text=True, timeout=300,
                          preexec_fn=limit_file_size(len(checkpoint) // 2))
    assert full.returncode == 1 and "Traceback" not in full.stderr, full.stderr[-3000:]
    assert (f"could not write checkpoint {folder / 'checkpoint.pt'}: the disk is full or a "
            "file-size limit was hit (File too large); the previous checkpoint is intact"
            ) in full.stderr
    same = [argument for argument in more if not argument.startswith("resume=")]
    assert full.stderr.strip().endswith("Free space and resume with: python run.py "
                                        + " ".join(same) + " resume=true")
    assert (folder / "checkpoint.pt").read_bytes() == checkpoint
    assert not list(folder.glob("*.part")) and not (folder / runs.LOCK_NAME).exists()


def nan_policy(library: Path, name: str = "Adv1") -> Path:
    """A library policy of the YSNP blocker whose second layer's weights hold a NaN."""
    network = make_trainable_policy("you_shall_not_pass", "blocker").network
    with torch.no_grad():
        tensor = dict(network.named_parameters())[name_of_second_weight(network)]
        tensor[0, 0] = float("nan")
    return save_policy(library / "you_shall_not_pass" / f"{name}.pt", network,
                       {"group": "blocker"})


def name_of_second_weight(network) -> str:
    return [name for name, _ in network.named_parameters() if name.endswith("weight")][1]


@pytest.mark.parametrize("pipeline,override", [("score", "opponent=Adv1"),
                                               ("attack", "init_from=Adv1")])
def test_a_policy_with_non_finite_weights_is_refused_naming_the_file_and_tensor(
        pipeline, override, tmp_path, zoo_root):
    library = tmp_path / "library"
    path = nan_policy(library)
    second = name_of_second_weight(make_trainable_policy("you_shall_not_pass", "blocker").network)
    folder = tmp_path / "run"
    with pytest.raises(RunError, match=re.escape(
            f"{path} holds non-finite weights: {second} (1 of its")):
        hydra_run([*SMALL[pipeline], override, f"zoo.library={library}"], folder, zoo_root)
    assert list(folder.iterdir()) == []


def test_a_checkpoint_with_non_finite_weights_falls_back_to_the_previous_one(attack_folder,
                                                                            zoo_root, caplog):
    state = torch.load(attack_folder / "checkpoint.pt", weights_only=True)
    first = next(iter(state["network"]))
    state["network"][first] = torch.full_like(state["network"][first], float("inf"))
    torch.save(state, attack_folder / "checkpoint.pt")
    with caplog.at_level(logging.WARNING):
        result = hydra_run([*SMOKE, "resume=true", "ppo.collector.total_frames=384"],
                           attack_folder, zoo_root)
    assert f"non-finite weights: {first}" in caplog.text and "at 128 frames" in caplog.text
    assert result["frames"] == 384


def test_no_zoo_and_no_network_is_one_line_saying_how_to_use_a_local_zoo(tmp_path):
    unreachable = "http://127.0.0.1:9"  # nothing listens there: the download really fails
    result = subprocess.run(
        [sys.executable, "run.py", *SMALL["score"], f"hydra.run.dir={tmp_path / 'run'}"],
        cwd=REPO, capture_output=True, text=True, timeout=300,
        env={**os.environ, "https_proxy": unreachable, "HTTPS_PROXY": unreachable})
    assert result.returncode == 1 and "Traceback" not in result.stderr, result.stderr[-3000:]
    [line] = [line for line in result.stderr.splitlines() if line.startswith("Error:")]
    assert "could not download zoo file you-shall-not-pass/" in line
    assert "pass zoo.root=/path/to/agent-zoo" in line


def test_a_truncated_score_json_is_named_on_resume_and_in_the_merge(tmp_path, zoo_root):
    folder = tmp_path / "sweep" / "0"
    hydra_run(SMALL["score"], folder, zoo_root)
    path = folder / "score.json"
    path.write_text(path.read_text()[:100])
    with pytest.raises(RunError, match=re.escape(f"{path} is cut short or damaged")
                       + ".*Delete it.*overwrite=true"):
        hydra_run([*SMALL["score"], "resume=true"], folder, zoo_root)
    merge = subprocess.run([sys.executable, "-m", "torchrl_adv.pipelines.reports.score_matrix",
                            str(tmp_path / "sweep")], cwd=REPO, capture_output=True, text=True)
    assert merge.returncode == 2 and "Traceback" not in merge.stderr
    assert f"{path} is cut short or damaged" in merge.stderr


def test_the_time_left_follows_the_steady_rate_not_the_warm_up():
    from torchrl_adv.pipelines.training.ppo import RecentRate, format_duration

    # make attack: 20M frames of 6400-frame batches; the first two batches at 375 and 480
    # frames/s (the collector starting, the caches cold), then the steady 1850 frames/s.
    rate, total, done = RecentRate(window=10), 20_000_000, 0
    assert rate.seconds_left(total) is None and format_duration(None) == "?"
    for frames_per_second in (375, 480, *[1850] * 12):
        rate.add(6400, 6400 / frames_per_second)
        done += 6400
    assert rate.seconds_left(total - done) == pytest.approx((total - done) / 1850)
    assert format_duration(rate.seconds_left(total - done)) == "2h59m"
    rate = RecentRate(window=10)
    rate.add(6400, 6400 / 375)
    rate.add(6400, 6400 / 480)  # after two batches: the second's rate, not the start's
    assert rate.seconds_left(6400 * 480) == pytest.approx(6400)
    assert format_duration(754) == "12m34s" and format_duration(45) == "45s"


def test_a_multirun_with_bad_jobs_lists_them_all_and_runs_none(tmp_path, zoo_root):
    sweep = tmp_path / "sweep"
    result = subprocess.run(
        [sys.executable, "run.py", "-m", *SMALL["score"], "seed=abc,0,-1",
         f"zoo.root={zoo_root}", f"hydra.sweep.dir={sweep}"],
        cwd=REPO, capture_output=True, text=True, timeout=300)
    assert result.returncode == 1 and "Traceback" not in result.stderr, result.stderr[-3000:]
    assert "2 job(s) of this multirun are invalid; none was started" in result.stderr
    assert re.search(r"seed=abc .*: seed must be an integer >= 0, got 'abc'", result.stderr)
    assert re.search(r"seed=-1 .*: seed must be an integer >= 0, got -1", result.stderr)
    assert "seed=0 " not in result.stderr and not sweep.exists()  # the good job did not run


@pytest.mark.parametrize("mode,key", [("run", "hydra.run.dir"), ("multirun", "hydra.sweep.dir")])
def test_a_run_folder_under_a_file_is_one_line_naming_the_path(mode, key, tmp_path, zoo_root):
    (tmp_path / "notes.txt").write_text("a file, not a folder")
    folder = tmp_path / "notes.txt" / "run"
    result = subprocess.run(
        [sys.executable, "run.py", *(["-m"] if mode == "multirun" else []), *SMALL["score"],
         f"zoo.root={zoo_root}", f"{key}={folder}"],
        cwd=REPO, capture_output=True, text=True, timeout=300)
    assert result.returncode == 1 and "Traceback" not in result.stderr, result.stderr[-3000:]
    assert result.stderr.strip() == (
        f"Error: {key}={folder} cannot be a run folder: it lies under {tmp_path / 'notes.txt'}, "
        f"which is a file. Choose another folder ({key}=...)")


def test_a_seeds_sweep_folder_pasted_as_a_player_is_read_as_that_path(tmp_path):
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import OverrideParseException

    adversary = ("results/runs/seeds_ysnp_ZooV1/attack.shaping=victim_value,seed=1/"
                 "adversary.pt")
    with pytest.raises(OverrideParseException):  # pasted bare, Hydra's grammar refuses it
        OverridesParser.create().parse_overrides([f"opponent={adversary}"])
    pasted = runs.pasteable_override("opponent", adversary)
    assert pasted == f"\"opponent='{adversary}'\""
    [override] = OverridesParser.create().parse_overrides(shlex.split(pasted))
    assert not override.is_sweep_override() and override.value() == adversary
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base=None):
        cfg = compose("config", overrides=["+experiment=score", *shlex.split(pasted)])
    assert cfg.opponent == adversary
    assert runs.pasteable_override("opponent", "ZooO1") == "opponent=ZooO1"


def test_the_resume_command_names_the_folder_and_resume_true():
    argv = ["run.py", "+experiment=score", "overwrite=true", "opponent='a=b,c'"]
    command = interrupts.resume_command(argv, "hydra.run.dir", "outputs/score/x y")
    assert shlex.split(command) == ["python", "run.py", "+experiment=score", "opponent='a=b,c'",
                                    "hydra.run.dir=outputs/score/x y", "resume=true"]
    named = ["run.py", "-m", "hydra.sweep.dir=here", "resume=false"]
    assert interrupts.resume_command(named, "hydra.sweep.dir", "there") == \
        "python run.py -m hydra.sweep.dir=here resume=true"
