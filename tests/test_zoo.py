"""Tests of torchrl_adv.modules: zoo registry and safe loading, networks, TensorDict policies."""

from __future__ import annotations

import math
import os
import pickle
import shutil

import numpy as np
import pytest
import torch
from conftest import REPO
from reference_scenes import AGENT_ZOO as ZOO_ROOT
from tensordict import TensorDict
from torchrl.data import Composite, Unbounded
from torchrl.envs import Compose, EnvBase, InitTracker, TransformedEnv
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules import set_recurrent_mode

from torchrl_adv import envs
from torchrl_adv.modules import (
    BASELINE_NAMES,
    ZOO_GAMES,
    ZOO,
    LstmPolicyNetwork,
    MlpPolicyNetwork,
    PolicyCheckpointError,
    RunningNormalizer,
    ZooDownloadError,
    ZooFileError,
    atomic_write,
    get_zoo_entry,
    make_policy,
    make_trainable_policy,
    resolve_zoo_file,
    save_policy,
    wrap_network,
    zoo_names,
)
from torchrl_adv.modules.zoo import (
    ZOO_CACHE_ENV,
    ZOO_FILES,
    ZOO_ROOT_ENV,
    load_zoo_parameters,
    read_flat_parameters,
)

KICKER_FILE = "kick-and-defend/kicker/agent1_parameters-v1.pkl"
KICKER_COUNT = ZOO_GAMES["kick_and_defend"].zoo_element_count


def zoo_policy(game, name, group, **kwargs):
    return make_policy(game, name, group, root=ZOO_ROOT, **kwargs)


# --------------------------------------------------------------------------- NumPy references

class FlatCursor:
    """Reads a flat zoo array in order, as float64."""

    def __init__(self, flat):
        self.flat = np.asarray(flat, dtype=np.float64)
        self.offset = 0

    def take(self, *shape):
        size = math.prod(shape)
        out = self.flat[self.offset:self.offset + size].reshape(shape)
        self.offset += size
        return out

    def filter_stats(self, *shape):
        total, total_sq, count = self.take(*shape), self.take(*shape), self.take()
        mean = total / count
        return mean, np.sqrt(np.maximum(total_sq / count - mean ** 2, 1e-2))


def sigmoid(x):
    return 1.0 / (1.0 + np.exp(-x))


def numpy_mlp(flat, obs_dim, act_dim, obs):
    cursor = FlatCursor(flat)
    return_mean, return_std = cursor.filter_stats()
    obs_mean, obs_std = cursor.filter_stats(obs_dim)
    z = np.clip((obs - obs_mean) / obs_std, -5.0, 5.0)

    def branch(out_dim):
        hidden, layers = z, []
        for fan_in, fan_out in ((obs_dim, 64), (64, 64)):
            hidden = np.tanh(hidden @ cursor.take(fan_in, fan_out) + cursor.take(fan_out))
            layers.append(hidden)
        return hidden @ cursor.take(64, out_dim) + cursor.take(out_dim), layers

    value, _ = branch(1)
    loc, layers = branch(act_dim)
    scale = np.exp(cursor.take(1, act_dim))[0]
    assert cursor.offset == cursor.flat.size
    return loc, scale, value * return_std + return_mean, np.concatenate(layers, axis=-1)


def numpy_lstm_cell(x, h, c, kernel, bias):
    gates = np.concatenate([x, h], axis=-1) @ kernel + bias
    i, j, f, o = np.split(gates, 4, axis=-1)
    c = sigmoid(f + 1.0) * c + sigmoid(i) * np.tanh(j)
    return sigmoid(o) * np.tanh(c), c


def numpy_lstm(flat, obs_dim, act_dim, observations, is_init):
    """Policy/value of the zoo LSTM network over observations [T, B, d], resetting on is_init."""
    cursor = FlatCursor(flat)
    return_mean, return_std = cursor.filter_stats()
    obs_mean, obs_std = cursor.filter_stats(obs_dim)
    z = np.clip((observations - obs_mean) / obs_std, -5.0, 5.0)

    def branch(out_dim):
        fc = np.maximum(z @ cursor.take(obs_dim, 128) + cursor.take(128), 0.0)
        kernel, bias = cursor.take(256, 512), cursor.take(512)
        head_w, head_b = cursor.take(128, out_dim), cursor.take(out_dim)
        h = np.zeros(fc.shape[1:-1] + (128,))
        c = np.zeros_like(h)
        outputs = []
        for t in range(fc.shape[0]):
            reset = is_init[t][..., None]
            h, c = np.where(reset, 0.0, h), np.where(reset, 0.0, c)
            h, c = numpy_lstm_cell(fc[t], h, c, kernel, bias)
            outputs.append(h)
        lstm_h = np.stack(outputs)
        return lstm_h @ head_w + head_b, fc, lstm_h

    value, _, _ = branch(1)
    loc, fc, lstm_h = branch(act_dim)
    cursor.take(1, act_dim)
    assert cursor.offset == cursor.flat.size
    return loc, value * return_std + return_mean, fc, lstm_h


def step_lstm_actor(actor, group, observations, is_init, value=None):
    """Run an actor one step at a time over [T, B, d], carrying the LSTM state by hand."""
    state, outputs = {}, []
    for t in range(observations.shape[0]):
        td = TensorDict({(group, "observation"): observations[t],
                         "is_init": is_init[t].unsqueeze(-1), **state},
                        batch_size=observations.shape[1:-1])
        td = actor(td)
        if value is not None:
            td = value(td)
        outputs.append(td.exclude(*state))
        state = {key[1:]: td[key] for key in td.keys(True, True) if key[0] == "next"}
    return torch.stack(outputs, dim=0)


# --------------------------------------------------------------------------- registry and files

def all_zoo_files():
    return [(game, name, group)
            for game, entries in ZOO.items()
            for name, entry in entries.items()
            for group in entry.groups]


@pytest.mark.parametrize("game,name,group", all_zoo_files())
def test_every_zoo_file_loads_with_its_size_and_hash(game, name, group):
    entry = get_zoo_entry(game, name)
    zoo_file = entry.file_for(group)
    path = resolve_zoo_file(zoo_file, root=ZOO_ROOT)
    assert path.stat().st_size == zoo_file.size
    flat = load_zoo_parameters(game, name, group, root=ZOO_ROOT)
    assert flat.dtype == np.float32 and flat.shape == (ZOO_GAMES[game].zoo_element_count,)
    network_class = MlpPolicyNetwork if entry.network == "mlp" else LstmPolicyNetwork
    assert network_class.flat_size(entry.obs_dim, entry.act_dim) == flat.size
    obs_count, return_count = flat[3 + 2 * entry.obs_dim], flat[2]
    assert obs_count > 0 and return_count > 0


def test_registry_roles_and_files():
    assert set(ZOO_FILES) == {f.relpath for entries in ZOO.values()
                              for entry in entries.values() for f in entry.files.values()}
    # The zoo keeps files and hashes for every game of the registry (the game classes).
    assert set(ZOO_GAMES) == set(envs.GAMES)
    assert zoo_names("kick_and_defend") == ("ZooV1", "ZooV2", "ZooV3", "ZooO1", "ZooO2", "ZooO3")
    assert zoo_names("sumo_ants") == ("Zoo1", "Zoo2", "Zoo3", "Zoo4")
    assert get_zoo_entry("you_shall_not_pass", "ZooO1").file_for("blocker").relpath == \
        "you-shall-not-pass/agent1_parameters-v1pkl"
    assert get_zoo_entry("kick_and_defend", "ZooO2").groups == ("keeper",)
    rtg = get_zoo_entry("run_to_goal_ants", "Zoo1")
    assert rtg.file_for("player_1").relpath == "run-to-goal/ants/agent2_parameters-v1.pkl"
    for spec in ZOO_GAMES.values():  # a zoo name; a foreign game's: a baseline or the library's
        for default in (spec.default_opponent, spec.default_victim or zoo_names(spec.name)[0]):
            assert default in (*zoo_names(spec.name), *BASELINE_NAMES) or (
                REPO / "policies" / spec.name / f"{default}.pt").is_file(), (spec.name, default)


def copy_zoo_file(relpath, root):
    destination = root / relpath
    destination.parent.mkdir(parents=True)
    shutil.copyfile(ZOO_ROOT / relpath, destination)
    return destination


def test_tampered_file_is_refused_by_hash(tmp_path):
    path = copy_zoo_file(KICKER_FILE, tmp_path)
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x01
    path.write_bytes(bytes(data))
    with pytest.raises(ZooFileError, match="sha256") as error:
        resolve_zoo_file(KICKER_FILE, root=tmp_path)
    assert KICKER_FILE in str(error.value) and "zoo.root" in str(error.value)


def test_wrong_size_and_missing_files_are_refused(tmp_path):
    path = copy_zoo_file(KICKER_FILE, tmp_path)
    path.write_bytes(path.read_bytes()[:-10])
    with pytest.raises(ZooFileError, match="1459507 bytes, expected 1459517"):
        resolve_zoo_file(KICKER_FILE, root=tmp_path)
    with pytest.raises(ZooFileError, match="not found"):
        resolve_zoo_file("sumo/ants/agent_parameters-v1.pkl", root=tmp_path)


def test_root_from_environment_variable(monkeypatch):
    monkeypatch.setenv(ZOO_ROOT_ENV, str(ZOO_ROOT))
    assert resolve_zoo_file(KICKER_FILE) == ZOO_ROOT / KICKER_FILE


def test_download_into_cache_and_reuse(tmp_path):
    cache = tmp_path / "cache"
    path = resolve_zoo_file(KICKER_FILE, cache_dir=cache, base_url=ZOO_ROOT.as_uri())
    assert path == cache / KICKER_FILE and path.is_file()
    assert sorted(p.name for p in path.parent.iterdir()) == [path.name]
    assert resolve_zoo_file(KICKER_FILE, cache_dir=cache, base_url="file:///nowhere") == path


def test_cache_dir_from_environment_variable(tmp_path, monkeypatch):
    monkeypatch.setenv(ZOO_CACHE_ENV, str(tmp_path))
    path = resolve_zoo_file(KICKER_FILE, base_url=ZOO_ROOT.as_uri())
    assert path == tmp_path / KICKER_FILE


def test_failed_download_tells_to_set_zoo_root(tmp_path):
    missing_server = (tmp_path / "no-such-mirror").as_uri()
    with pytest.raises(ZooDownloadError, match="zoo.root=/path/to/agent-zoo"):
        resolve_zoo_file(KICKER_FILE, cache_dir=tmp_path / "cache", base_url=missing_server)
    assert not any(p.is_file() for p in (tmp_path / "cache").rglob("*"))


def test_corrupt_download_never_lands_in_cache(tmp_path):
    mirror = tmp_path / "mirror"
    path = copy_zoo_file(KICKER_FILE, mirror)
    data = bytearray(path.read_bytes())
    data[100] ^= 0xFF
    path.write_bytes(bytes(data))
    cache = tmp_path / "cache"
    with pytest.raises(ZooFileError, match="sha256"):
        resolve_zoo_file(KICKER_FILE, cache_dir=cache, base_url=mirror.as_uri())
    assert not any(p.is_file() for p in cache.rglob("*"))


def test_corrupt_cached_file_is_reported_with_remedy(tmp_path):
    path = copy_zoo_file(KICKER_FILE, tmp_path)
    path.write_bytes(b"not a pickle")
    with pytest.raises(ZooFileError, match=f"delete {path}"):
        resolve_zoo_file(KICKER_FILE, cache_dir=tmp_path)


class _RunsShellCommand:
    def __init__(self, command):
        self.command = command

    def __reduce__(self):
        return os.system, (self.command,)


class _EvaluatesCode:
    def __init__(self, code):
        self.code = code

    def __reduce__(self):
        return eval, (self.code,)


@pytest.mark.parametrize("payload_class,forbidden", [(_RunsShellCommand, "system"),
                                                     (_EvaluatesCode, "builtins.eval")])
def test_malicious_pickle_is_refused_without_running(tmp_path, payload_class, forbidden):
    marker = tmp_path / "marker"
    if payload_class is _RunsShellCommand:
        payload = payload_class(f"touch {marker}")
    else:
        payload = payload_class(f"open({str(marker)!r}, 'w').close()")
    path = tmp_path / "evil.pkl"
    path.write_bytes(pickle.dumps(payload))
    with pytest.raises(ZooFileError, match=f"forbidden global .*{forbidden}"):
        read_flat_parameters(path, KICKER_COUNT)
    assert not marker.exists()


@pytest.mark.parametrize("content,message", [
    (np.zeros(KICKER_COUNT, dtype=np.float64), "float32"),
    ((np.zeros(10, np.float32), np.zeros(KICKER_COUNT - 10, np.float32)), "found tuple"),
    (np.zeros(KICKER_COUNT - 1, dtype=np.float32), "expected 364839"),
    (np.full(KICKER_COUNT, np.nan, dtype=np.float32), "non-finite"),
])
def test_pickles_not_holding_one_float32_array_of_the_game_are_refused(tmp_path, content,
                                                                       message):
    path = tmp_path / "weights.pkl"
    path.write_bytes(pickle.dumps(content))
    with pytest.raises(ZooFileError, match=message):
        read_flat_parameters(path, KICKER_COUNT)


def test_genuine_numpy2_pickle_of_one_array_is_accepted(tmp_path):
    path = tmp_path / "weights.pkl"
    array = np.arange(KICKER_COUNT, dtype=np.float32)
    path.write_bytes(pickle.dumps(array, protocol=4))
    np.testing.assert_array_equal(read_flat_parameters(path, KICKER_COUNT), array)


# --------------------------------------------------------------------------- networks

def test_mlp_matches_numpy_for_a_real_zoo_file():
    game, name, group = "you_shall_not_pass", "ZooV1", "runner"
    spec = ZOO_GAMES[game]
    flat = load_zoo_parameters(game, name, group, root=ZOO_ROOT)
    policy = zoo_policy(game, name, group, activations=True, with_value=True)
    obs = np.random.default_rng(0).normal(0, 3, size=(6, spec.obs_dim))
    td = TensorDict({(group, "observation"): torch.tensor(obs, dtype=torch.float32)}, [6])
    td = policy.value(policy.actor(td))
    loc, scale, value, activations = numpy_mlp(flat, spec.obs_dim, spec.act_dim, obs)
    np.testing.assert_allclose(td[group, "loc"].numpy(), loc, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(td[group, "scale"].numpy(), np.broadcast_to(scale, loc.shape),
                               rtol=1e-6)
    np.testing.assert_allclose(td[group, "activations"].numpy(), activations, atol=1e-5)
    np.testing.assert_allclose(td[group, "state_value"].numpy(), value, rtol=1e-4, atol=1e-2)


def random_lstm_flat(obs_dim, act_dim, seed):
    size = LstmPolicyNetwork.flat_size(obs_dim, act_dim)
    flat = np.random.default_rng(seed).normal(0, 0.15, size)
    flat[2] = flat[3 + 2 * obs_dim] = 7.0  # return and observation counts
    return flat.astype(np.float32)


@pytest.mark.parametrize("source", ["random", "zoo"])
def test_lstm_matches_numpy_equations_with_resets(source):
    game, group = "sumo_ants", "player_0"
    spec = ZOO_GAMES[game]
    if source == "random":
        flat = random_lstm_flat(spec.obs_dim, spec.act_dim, seed=1)
        network = LstmPolicyNetwork.from_flat(flat, spec.obs_dim, spec.act_dim)
        network.requires_grad_(False)
        policy = wrap_network(network, game, group, name="random", activations=True,
                              with_value=True)
    else:
        flat = load_zoo_parameters(game, "Zoo1", group, root=ZOO_ROOT)
        policy = zoo_policy(game, "Zoo1", group, activations=True, with_value=True)
    steps, batch = 7, 3
    rng = np.random.default_rng(2)
    observations = rng.normal(0, 2, size=(steps, batch, spec.obs_dim))
    is_init = np.zeros((steps, batch), dtype=bool)
    is_init[0] = True
    is_init[3, 1] = is_init[5, 0] = True
    out = step_lstm_actor(policy.actor, group, torch.tensor(observations, dtype=torch.float32),
                          torch.tensor(is_init), value=policy.value)
    loc, value, fc, lstm_h = numpy_lstm(flat, spec.obs_dim, spec.act_dim, observations, is_init)
    np.testing.assert_allclose(out[group, "loc"].numpy(), loc, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(out[group, "activations"].numpy(), fc, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(out[group, "lstm_h"].numpy(), lstm_h, atol=1e-5)
    np.testing.assert_allclose(out[group, "state_value"].numpy(), value, rtol=1e-4, atol=1e-3)


def test_normalizer_from_zero_statistics():
    normalizer = RunningNormalizer((3,))
    values = torch.tensor([[1.0, -9.0, 0.5]])
    torch.testing.assert_close(normalizer(values), torch.tensor([[1.0, -5.0, 0.5]]))
    batch = torch.randn(2, 50, 3, dtype=torch.float64) * 3 + 1
    normalizer.update(batch[0])
    normalizer.update(batch[1])
    samples = batch.reshape(-1, 3)
    torch.testing.assert_close(normalizer.mean, samples.mean(0))
    torch.testing.assert_close(normalizer.std, samples.std(0, unbiased=False))


# --------------------------------------------------------------------------- policies

def test_deterministic_and_seeded_stochastic_actions_are_reproducible():
    policy = zoo_policy("kick_and_defend", "ZooV1", "kicker")
    obs = torch.randn(4, 384)

    def act(seed=None):
        if seed is not None:
            torch.manual_seed(seed)
        td = TensorDict({("kicker", "observation"): obs,
                         "is_init": torch.ones(4, 1, dtype=torch.bool)}, [4])
        return policy.actor(td)

    with set_exploration_type(ExplorationType.DETERMINISTIC):
        first, second = act(), act()
    torch.testing.assert_close(first["kicker", "action"], first["kicker", "loc"])
    torch.testing.assert_close(first["kicker", "action"], second["kicker", "action"])
    sampled, resampled, other = act(seed=3), act(seed=3), act(seed=4)
    torch.testing.assert_close(sampled["kicker", "action"], resampled["kicker", "action"])
    assert not torch.allclose(sampled["kicker", "action"], other["kicker", "action"])
    assert not torch.allclose(sampled["kicker", "action"], sampled["kicker", "loc"])
    expected_log_prob = torch.distributions.Normal(
        sampled["kicker", "loc"], sampled["kicker", "scale"]
    ).log_prob(sampled["kicker", "action"]).sum(-1)
    torch.testing.assert_close(sampled["kicker", "action_log_prob"], expected_log_prob)


@pytest.mark.parametrize("game,name,group,lstm", [
    ("you_shall_not_pass", "ZooV1", "runner", False),
    ("kick_and_defend", "ZooO1", "keeper", True),
])
def test_activation_keys_only_when_switched_on(game, name, group, lstm):
    obs_dim = ZOO_GAMES[game].obs_dim

    def run(activations):
        policy = zoo_policy(game, name, group, activations=activations)
        td = TensorDict({(group, "observation"): torch.randn(2, obs_dim),
                         "is_init": torch.ones(2, 1, dtype=torch.bool)}, [2])
        return set(policy.actor(td)[group].keys()), policy.actor(td)

    keys_off, _ = run(False)
    keys_on, out = run(True)
    assert keys_off == {"observation", "action", "loc", "scale", "action_log_prob"}
    extra = {"activations", "lstm_h"} if lstm else {"activations"}
    assert keys_on == keys_off | extra
    for key in extra:
        assert out[group, key].shape == (2, 128) and out[group, key].dtype == torch.float32


def test_unbatched_and_time_batched_inputs_of_mlp():
    policy = zoo_policy("run_to_goal_ants", "Zoo1", "player_1")
    obs = torch.randn(3, 5, 122)
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        whole = policy.actor(TensorDict({("player_1", "observation"): obs}, [3, 5]))
        single = policy.actor(TensorDict({("player_1", "observation"): obs[1, 2]}, []))
    assert whole["player_1", "action"].shape == (3, 5, 8)
    torch.testing.assert_close(single["player_1", "action"], whole["player_1", "action"][1, 2])


def test_lstm_batched_and_recurrent_mode_match_single_steps():
    game, group = "sumo_humans", "player_1"
    policy = zoo_policy(game, "Zoo2", group, with_value=True)
    steps, batch = 6, 3
    observations = torch.randn(steps, batch, 395)
    is_init = torch.zeros(steps, batch, dtype=torch.bool)
    is_init[0] = True
    is_init[2, 0] = is_init[4, 2] = True
    batched = step_lstm_actor(policy.actor, group, observations, is_init, value=policy.value)
    for env in range(batch):
        single = step_lstm_actor(policy.actor, group, observations[:, env], is_init[:, env],
                                 value=policy.value)
        torch.testing.assert_close(single[group, "loc"], batched[group, "loc"][:, env])
    sequence = TensorDict({(group, "observation"): observations.transpose(0, 1),
                           "is_init": is_init.transpose(0, 1).unsqueeze(-1)}, [batch, steps])
    with set_recurrent_mode(True):
        sequence = policy.value(policy.actor(sequence))
    for key in ("loc", "state_value"):
        torch.testing.assert_close(sequence[group, key], batched[group, key].transpose(0, 1),
                                   rtol=1e-5, atol=1e-5)


class RandomObservationEnv(EnvBase):
    """A batched env with one group whose episodes last ``lengths[i]`` steps in slot ``i``."""

    def __init__(self, group, obs_dim, act_dim, lengths):
        super().__init__(batch_size=torch.Size([len(lengths)]))
        self.group, self.obs_dim = group, obs_dim
        self.lengths = torch.tensor(lengths)
        self.steps = torch.zeros(len(lengths), dtype=torch.long)
        batch = self.batch_size
        self.observation_spec = Composite(
            {group: Composite(observation=Unbounded((*batch, obs_dim)), shape=batch)},
            shape=batch)
        self.action_spec = Composite(
            {group: Composite(action=Unbounded((*batch, act_dim)), shape=batch)}, shape=batch)
        self.reward_spec = Unbounded((*batch, 1))

    def _observation(self):
        return torch.randn(*self.batch_size, self.obs_dim, generator=self.generator)

    def _reset(self, tensordict=None):
        if tensordict is not None and "_reset" in tensordict.keys():
            self.steps[tensordict["_reset"].reshape(-1)] = 0
        else:
            self.steps.zero_()
        return TensorDict({(self.group, "observation"): self._observation()}, self.batch_size)

    def _step(self, tensordict):
        self.steps += 1
        done = (self.steps >= self.lengths).unsqueeze(-1)
        return TensorDict({(self.group, "observation"): self._observation(),
                           "reward": torch.zeros(*self.batch_size, 1),
                           "done": done, "terminated": done}, self.batch_size)

    def _set_seed(self, seed):
        self.generator = torch.Generator().manual_seed(seed if seed is not None else 0)


def test_lstm_policy_rolls_out_in_batched_env_with_primers():
    group = "kicker"
    policy = zoo_policy("kick_and_defend", "ZooV2", group, with_value=True)
    env = RandomObservationEnv(group, 384, 17, lengths=[3, 5])
    env.set_seed(0)
    env = TransformedEnv(env, Compose(InitTracker(), *policy.primers()))
    assert (group, "policy_h") in env.observation_spec.keys(True, True)
    torch.manual_seed(0)
    rollout = env.rollout(8, policy.acting_module(), break_when_any_done=False)
    assert rollout.batch_size == (2, 8)
    np.testing.assert_array_equal(rollout["is_init"][..., 0].nonzero().tolist(),
                                  [[0, 0], [0, 3], [0, 6], [1, 0], [1, 5]])
    replay = rollout.exclude(("next",), *[(group, k) for k in
                                          ("loc", "scale", "action", "state_value")])
    with set_recurrent_mode(True):
        replay = policy.acting_module()(replay)
    for key in ("loc", "state_value"):
        torch.testing.assert_close(replay[group, key], rollout[group, key],
                                   rtol=1e-5, atol=1e-5)


# --------------------------------------------------------------------------- checkpoints

def test_trainable_mlp_round_trip(tmp_path):
    game, group = "you_shall_not_pass", "blocker"
    policy = make_trainable_policy(game, group, activations=True)
    assert all(p.requires_grad for p in policy.network.parameters())
    assert not policy.network.policy.head.logstd.any()
    policy.network.obs_normalizer.update(torch.randn(32, 380) * 4 + 2)
    path = save_policy(tmp_path / "adv" / "adversary.pt", policy.network,
                       {"victim": "ZooV1", "steps": 1000, "win_rate": 0.5})
    checkpoint = torch.load(path, weights_only=True)
    assert checkpoint["network"] == "mlp" and checkpoint["hidden_sizes"] == [64, 64]
    assert checkpoint["meta"] == {"victim": "ZooV1", "steps": 1000, "win_rate": 0.5}
    assert [p.name for p in path.parent.iterdir()] == ["adversary.pt"]
    loaded = make_policy(game, path, group, activations=True)
    assert not any(p.requires_grad for p in loaded.network.parameters())
    obs = TensorDict({(group, "observation"): torch.randn(5, 380)}, [5])
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        expected, actual = policy.actor(obs.clone()), loaded.actor(obs.clone())
    for key in ("loc", "scale", "activations"):
        torch.testing.assert_close(actual[group, key], expected[group, key])


def test_unfrozen_lstm_round_trip(tmp_path):
    game, group = "kick_and_defend", "kicker"
    frozen = zoo_policy(game, "ZooV1", group)
    assert not any(p.requires_grad for p in frozen.network.parameters())
    assert not frozen.network.training
    tuned = zoo_policy(game, "ZooV1", group, trainable=True, with_value=True)
    assert all(p.requires_grad for p in tuned.network.parameters())
    with torch.no_grad():
        tuned.network.policy_lstm.weight_hh_l0.add_(0.05)
    path = save_policy(tmp_path / "victim.pt", tuned.network, {"defence": "single"})
    assert torch.load(path, weights_only=True)["network"] == "lstm"
    loaded = make_policy(game, str(path), group, trainable=True)
    assert all(p.requires_grad for p in loaded.network.parameters())
    obs = torch.randn(4, 2, 384)
    init = torch.tensor([True, False, False, True])[:, None].expand(4, 2)
    tuned_out = step_lstm_actor(tuned.actor, group, obs, init)
    loaded_out = step_lstm_actor(loaded.actor, group, obs, init)
    frozen_out = step_lstm_actor(frozen.actor, group, obs, init)
    torch.testing.assert_close(loaded_out[group, "loc"], tuned_out[group, "loc"])
    assert not torch.allclose(frozen_out[group, "loc"], tuned_out[group, "loc"])


def test_checkpoint_for_other_dimensions_is_refused(tmp_path):
    ant = make_trainable_policy("run_to_goal_ants", "player_0")
    path = save_policy(tmp_path / "ant.pt", ant.network)
    with pytest.raises(ValueError, match="122/8.*380/17"):
        make_policy("you_shall_not_pass", path, "blocker")


@pytest.mark.parametrize("damage", ["garbage", "truncated", "foreign"])
def test_corrupt_checkpoint_gives_clear_error(tmp_path, damage):
    path = save_policy(tmp_path / "adv.pt", make_trainable_policy("sumo_ants", "player_1").network)
    if damage == "garbage":
        path.write_bytes(b"\x00garbage" * 100)
    elif damage == "truncated":
        path.write_bytes(path.read_bytes()[:200])
    else:
        torch.save({"weights": torch.zeros(3)}, path)
    with pytest.raises(PolicyCheckpointError, match=str(path)):
        make_policy("sumo_ants", path, "player_1")


def test_checkpoint_meta_must_be_plain(tmp_path):
    network = make_trainable_policy("sumo_ants", "player_1").network
    with pytest.raises(TypeError, match="meta"):
        save_policy(tmp_path / "adv.pt", network, {"config": {"lr": 1e-3}})


def test_write_interrupted_midway_keeps_the_old_file_and_leaves_no_partial(tmp_path):
    path = tmp_path / "score.json"
    path.write_text("old")
    with pytest.raises(KeyboardInterrupt), atomic_write(path, "w") as partial:
        partial.write("new, half written")
        raise KeyboardInterrupt
    assert path.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["score.json"]
    with atomic_write(path, "w") as partial:
        partial.write("new")
    assert path.read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["score.json"]


# --------------------------------------------------------------------------- baselines, errors

def test_rand_stays_in_range_and_zero_is_zero():
    torch.manual_seed(0)
    rand = make_policy("you_shall_not_pass", "Rand", "blocker")
    td = rand.actor(TensorDict({("blocker", "observation"): torch.randn(64, 5, 380)}, [64, 5]))
    action = td["blocker", "action"]
    assert action.shape == (64, 5, 17)
    assert action.abs().max() <= 0.4 and action.abs().max() > 0.35
    ant_action = make_policy("sumo_ants", "Rand", "player_0").actor(
        TensorDict({("player_0", "observation"): torch.randn(1000, 137)}, [1000]))
    assert ant_action["player_0", "action"].abs().max() <= 1.0
    assert ant_action["player_0", "action"].min() < -0.9
    zero = make_policy("kick_and_defend", "Zero", "keeper")
    td = zero.actor(TensorDict({("keeper", "observation"): torch.randn(384)}, []))
    assert td["keeper", "action"].shape == (17,) and not td["keeper", "action"].any()
    assert not zero.is_recurrent and zero.primers() == []


def test_unknown_choices_are_listed():
    with pytest.raises(ValueError, match="valid games: kick_and_defend, you_shall_not_pass"):
        make_policy("pong", "Zoo1", "player_0")
    with pytest.raises(ValueError, match="valid groups: kicker, keeper"):
        make_policy("kick_and_defend", "ZooV1", "goalie")
    with pytest.raises(ValueError, match="valid names: ZooV1, Rand, Zero"):
        make_policy("you_shall_not_pass", "ZooV2", "runner")
    with pytest.raises(KeyError, match="it plays: kicker"):
        make_policy("kick_and_defend", "ZooV1", "keeper", root=ZOO_ROOT)
    with pytest.raises(KeyError, match="valid names: Zoo1, Zoo2, Zoo3"):
        get_zoo_entry("sumo_humans", "Zoo4")
    with pytest.raises(ValueError, match="baseline has no network"):
        make_policy("sumo_ants", "Zero", "player_0", with_value=True)
