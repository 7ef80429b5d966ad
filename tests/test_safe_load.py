"""Safe loading (RELIABILITY.md S1-S6): nothing in a saved zip, buffer file or config is unpickled or evaluated."""

from __future__ import annotations

import base64
import contextlib
import json
import os
import re
import subprocess
import sys
import tracemalloc
import zipfile
from pathlib import Path
from typing import Any

import cloudpickle
import numpy as np
import pytest
import torch as th
import yaml
from gymnasium import spaces
from sb3_contrib import MaskablePPO
from stable_baselines3 import DDPG, PPO, TD3
from stable_baselines3.common.buffers import DictReplayBuffer, ReplayBuffer
from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise, VectorizedActionNoise
from stable_baselines3.common.utils import LinearSchedule
from stable_baselines3.common.vec_env import VecNormalize

import sb3_marl
from sb3_marl import make_vec_env
from sb3_marl.cli.run_loading import saved_config
from sb3_marl.common import buffer_io
from sb3_marl.common.buffer_io import (
    load_replay_buffer_npz,
    load_vecnormalize_json,
    save_replay_buffer_npz,
    save_vecnormalize_json,
)
from sb3_marl.config import ConfigError, load_hyperparams
from sb3_marl.registry import TESTED_ALGOS, get_algo, needs_continuous_actions
from sb3_marl.safe_load import METADATA_MEMBER, UnsafeModelFileError, json_to_space, space_to_json
from sb3_marl.saving import save_model

ROOT = Path(__file__).resolve().parents[1]
SPREAD = "mpe2/simple_spread_v3"
ON_POLICY = {"a2c", "ppo", "ppo_lstm", "ppo_mask", "mappo"}
ALL_SAVED_ALGOS = (*TESTED_ALGOS, "maddpg", "vdn", "mappo")


class Payload:
    """Unpickling this opens (creates) ``marker``: the proof that code from a file ran."""

    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self) -> tuple[Any, ...]:
        return (open, (self.marker, "w"))


def serialized(marker: Path) -> dict[str, str]:
    return {":type:": "<class 'object'>", ":serialized:": base64.b64encode(cloudpickle.dumps(Payload(marker))).decode()}


def rewrite(src: Path, dst: Path, data: Any = None, metadata: Any = None, members: dict[str, bytes] | None = None) -> Path:
    """Copy a zip, changing ``data`` (a function of the parsed JSON), the metadata or whole members."""
    with zipfile.ZipFile(src) as archive:
        contents = {name: archive.read(name) for name in archive.namelist()}
    if data is not None:
        parsed = json.loads(contents["data"])
        data(parsed)
        contents["data"] = json.dumps(parsed).encode()
    if metadata is not None:
        parsed = json.loads(contents[METADATA_MEMBER])
        metadata(parsed)
        contents[METADATA_MEMBER] = json.dumps(parsed).encode()
    contents.update(members or {})
    with zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as archive:
        for name, content in contents.items():
            archive.writestr(name, content)
    return dst


def predict(model: Any, obs: np.ndarray) -> np.ndarray:
    if isinstance(model, MaskablePPO):
        return model.predict(obs, deterministic=True, action_masks=np.ones((len(obs), 5), dtype=bool))[0]
    return model.predict(obs, deterministic=True)[0]


@pytest.fixture(scope="module")
def clean(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, np.ndarray, np.ndarray]:
    """A PPO zip saved by the package, observations and the model's deterministic actions on them."""
    env = make_vec_env(SPREAD, n_envs=1, seed=0, env_kwargs={"N": 2, "max_cycles": 10})
    model = PPO(
        "MlpPolicy", env, n_steps=32, batch_size=32, n_epochs=1, seed=0, device="cpu", policy_kwargs={"net_arch": [16]}
    )
    model.learn(64)
    path = save_model(model, tmp_path_factory.mktemp("clean") / "ppo")
    obs = np.stack([env.reset() for _ in range(3)]).reshape(-1, *(env.observation_space.shape or ()))
    env.close()
    return path, obs, predict(model, obs)


# ------------------------------------------------------------------------------------------------ S1
def test_s1_payload_in_known_keys_executes_nothing(clean: tuple[Path, np.ndarray, np.ndarray], tmp_path: Path) -> None:
    path, obs, expected = clean
    marker = tmp_path / "marker"

    def poison(data: dict[str, Any]) -> None:
        data["lr_schedule"] = serialized(marker)
        data["policy_class"] = serialized(marker)
        data["_last_obs"] = serialized(marker)

    bad = rewrite(path, tmp_path / "bad.zip", data=poison)
    model = sb3_marl.load(bad, device="cpu")
    assert not marker.exists()
    np.testing.assert_array_equal(predict(model, obs), expected)
    # The payload is live: SB3's own loader runs it.
    with contextlib.suppress(Exception):
        sb3_marl.load(bad, device="cpu", unsafe=True)
    assert marker.exists()


# ------------------------------------------------------------------------------------------------ S2
def test_s2_extra_serialized_key_is_refused(clean: tuple[Path, np.ndarray, np.ndarray], tmp_path: Path) -> None:
    path, _, _ = clean
    marker = tmp_path / "marker"
    bad = rewrite(path, tmp_path / "bad.zip", data=lambda data: data.update(innocent_looking_key=serialized(marker)))
    with pytest.raises(UnsafeModelFileError, match="'innocent_looking_key'") as err:
        sb3_marl.load(bad, device="cpu")
    assert "unsafe=True" in str(err.value) and "--unsafe-load" in str(err.value)
    assert not marker.exists()


def test_s2_metadata_cannot_name_classes_off_the_allow_list(
    clean: tuple[Path, np.ndarray, np.ndarray], tmp_path: Path
) -> None:
    path, _, _ = clean
    evil = {"$type": "class", "name": "os:system"}
    bad = rewrite(path, tmp_path / "bad.zip", metadata=lambda meta: meta["objects"].update(policy_class=evil))
    with pytest.raises(UnsafeModelFileError, match="class os:system is not on the allow-list"):
        sb3_marl.load(bad, device="cpu")
    obj = {"$type": "object", "class": "subprocess:Popen", "state": {}}
    bad = rewrite(path, tmp_path / "bad2.zip", metadata=lambda meta: meta["objects"].update(lr_schedule=obj))
    with pytest.raises(UnsafeModelFileError, match="subprocess:Popen"):
        sb3_marl.load(bad, device="cpu")


# ------------------------------------------------------------------------------------------------ S3
def test_s3_payload_in_a_pth_member_is_refused(clean: tuple[Path, np.ndarray, np.ndarray], tmp_path: Path) -> None:
    path, _, _ = clean
    marker = tmp_path / "marker"
    tensor_file = tmp_path / "payload.pth"
    th.save({"x": Payload(marker)}, tensor_file)
    bad = rewrite(path, tmp_path / "bad.zip", members={"pytorch_variables.pth": tensor_file.read_bytes()})
    with pytest.raises(UnsafeModelFileError, match="weights_only"):
        sb3_marl.load(bad, device="cpu")
    assert not marker.exists()


# ------------------------------------------------------------------------------------------------ S4
def fill(buffer: ReplayBuffer, rng: np.random.Generator, steps: int) -> None:
    obs_space = buffer.observation_space
    for _ in range(steps):
        if isinstance(obs_space, spaces.Dict):
            obs: Any = {
                key: rng.random((buffer.n_envs, *(sub.shape or ()))).astype(sub.dtype) for key, sub in obs_space.spaces.items()
            }
        else:
            obs = rng.random((buffer.n_envs, *(obs_space.shape or ()))).astype(np.float32)
        actions = rng.integers(0, 5, size=(buffer.n_envs, 1))
        infos = [{"TimeLimit.truncated": bool(rng.integers(2))} for _ in range(buffer.n_envs)]
        buffer.add(obs, obs, actions, rng.random(buffer.n_envs), rng.integers(2, size=buffer.n_envs), infos)


@pytest.mark.parametrize("dict_obs", [False, True])
def test_s4_replay_buffer_npz_round_trip_without_pickle(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, dict_obs: bool
) -> None:
    box = spaces.Box(-1, 1, (3,), np.float32)
    obs_space: spaces.Space = spaces.Dict({"a": box, "b": spaces.Box(0, 1, (2,), np.float32)}) if dict_obs else box
    cls = DictReplayBuffer if dict_obs else ReplayBuffer
    buffer = cls(40, obs_space, spaces.Discrete(5), n_envs=3)  # type: ignore[arg-type]
    fill(buffer, np.random.default_rng(0), 55)  # 40 // 3 = 13 steps kept per env: wraps around, pos 3
    path = save_replay_buffer_npz(buffer, tmp_path / "buffer.npz")
    assert path == tmp_path / "buffer.npz" and path.is_file()

    calls: list[dict[str, Any]] = []
    real_load = np.load

    def spy(*args: Any, **kwargs: Any) -> Any:
        calls.append(kwargs)
        return real_load(*args, **kwargs)

    monkeypatch.setattr(buffer_io.np, "load", spy)
    other = cls(40, obs_space, spaces.Discrete(5), n_envs=3)  # type: ignore[arg-type]
    load_replay_buffer_npz(other, path)
    assert calls and all(call.get("allow_pickle") is False for call in calls)
    assert (other.pos, other.full) == (buffer.pos, buffer.full) == (3, True)
    for name in ("observations", "next_observations"):
        saved, loaded = getattr(buffer, name), getattr(other, name)
        for key in saved if dict_obs else [None]:
            np.testing.assert_array_equal(loaded[key] if key else loaded, saved[key] if key else saved)
    for name in ("actions", "rewards", "dones", "timeouts"):
        np.testing.assert_array_equal(getattr(other, name), getattr(buffer, name))

    with pytest.raises(ValueError, match="saved buffer_size=13, the buffer has buffer_size=20"):
        load_replay_buffer_npz(cls(40, obs_space, spaces.Discrete(5), n_envs=2), path)  # type: ignore[arg-type]


def test_s4_partly_filled_buffer_stores_only_its_filled_rows(tmp_path: Path) -> None:
    box = spaces.Box(-1, 1, (50,), np.float32)
    buffer = ReplayBuffer(20000, box, spaces.Discrete(5), n_envs=2)
    fill(buffer, np.random.default_rng(1), 30)  # 30 of 10000 rows per env
    path = save_replay_buffer_npz(buffer, tmp_path / "buffer.npz")
    with np.load(path, allow_pickle=False) as data:
        assert data["observations"].shape == (30, 2, 50)
    full_size = buffer.observations.nbytes + buffer.next_observations.nbytes
    assert path.stat().st_size < full_size / 100
    other = ReplayBuffer(20000, box, spaces.Discrete(5), n_envs=2)
    load_replay_buffer_npz(other, path)
    assert (other.pos, other.full) == (30, False)
    for name in ("observations", "next_observations", "actions", "rewards", "dones", "timeouts"):
        np.testing.assert_array_equal(getattr(other, name), getattr(buffer, name))


def test_s4_npz_with_pickled_objects_is_refused(tmp_path: Path) -> None:
    marker = tmp_path / "marker"
    buffer = ReplayBuffer(10, spaces.Box(-1, 1, (3,), np.float32), spaces.Discrete(5))
    path = save_replay_buffer_npz(buffer, tmp_path / "buffer.npz")
    with np.load(path) as data:
        arrays = {name: data[name] for name in data.files}
    arrays["observations"] = np.array([Payload(marker)], dtype=object)
    np.savez(tmp_path / "evil.npz", allow_pickle=True, **arrays)
    with pytest.raises(ValueError, match="allow_pickle"):
        load_replay_buffer_npz(buffer, tmp_path / "evil.npz")
    assert not marker.exists()


def test_s4_vecnormalize_json_round_trip(tmp_path: Path) -> None:
    def make() -> VecNormalize:
        return VecNormalize(make_vec_env(SPREAD, n_envs=2, seed=0, env_kwargs={"N": 2}), clip_obs=7.0, gamma=0.95)

    env = make()
    env.reset()
    for _ in range(30):
        env.step(np.array([env.action_space.sample() for _ in range(env.num_envs)]))
    env.training = False
    path = save_vecnormalize_json(env, tmp_path / "vecnormalize.json")
    json.loads(path.read_text())  # plain JSON
    other = load_vecnormalize_json(make(), path)
    for name in ("mean", "var"):
        np.testing.assert_array_equal(getattr(other.obs_rms, name), getattr(env.obs_rms, name))
        np.testing.assert_array_equal(getattr(other.ret_rms, name), getattr(env.ret_rms, name))
    obs_rms: Any = env.obs_rms
    other_rms: Any = other.obs_rms
    assert other_rms.count == obs_rms.count and other.ret_rms.count == env.ret_rms.count
    np.testing.assert_array_equal(other.returns, env.returns)
    assert (other.clip_obs, other.gamma, other.training, other.norm_obs) == (7.0, 0.95, False, True)
    obs = np.random.default_rng(0).normal(size=(4, *(env.observation_space.shape or ())))
    np.testing.assert_array_equal(other.normalize_obs(obs), env.normalize_obs(obs))
    env.close()
    other.close()


# ------------------------------------------------------------------------------------------------ S5
def write_config(tmp_path: Path, block: str) -> Path:
    path = tmp_path / "ppo.yml"
    path.write_text(f"{SPREAD}:\n  n_timesteps: 1000\n  policy: MlpPolicy\n{block}")
    return path


def test_s4_oversized_vecnormalize_json_is_not_read(tmp_path: Path) -> None:
    path = tmp_path / "vecnormalize.json"
    with path.open("wb") as file:
        file.truncate(buffer_io.MAX_VECNORMALIZE_BYTES + 1)  # sparse: no disk space, no time
    env = VecNormalize(make_vec_env(SPREAD, n_envs=1, seed=0, env_kwargs={"N": 2}))
    with pytest.raises(buffer_io.BufferFileError, match=f"more than the {buffer_io.MAX_VECNORMALIZE_BYTES} a VecNormalize"):
        load_vecnormalize_json(env, path)
    env.close()


def test_s5_yaml_python_tags_are_config_errors(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    path = write_config(tmp_path, "  n_steps: !!python/object/apply:os.system ['touch marker']\n")
    with pytest.raises(ConfigError, match="unsafe YAML"):
        load_hyperparams(path, "ppo", SPREAD, algo_class=PPO)
    assert not (tmp_path / "marker").exists()
    # A saved run's config.yml, as enjoy.py reads it (yaml.safe_load).
    run = tmp_path / "ppo" / "env_1"
    (run / "env").mkdir(parents=True)
    (run / "env" / "config.yml").write_text("frame_stack: !!python/object/apply:os.system ['touch marker']\n")
    with pytest.raises(yaml.YAMLError):
        saved_config(run / "env.zip")
    assert not (tmp_path / "marker").exists()


def test_s5_strings_are_never_evaluated(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    path = write_config(tmp_path, "  normalize: \"os.system('touch marker')\"\n")
    with pytest.raises(ConfigError, match="a string would have to be evaluated"):
        load_hyperparams(path, "ppo", SPREAD, algo_class=PPO)
    path = write_config(tmp_path, "  policy_kwargs: \"dict(activation_fn=__import__('os').system('touch marker'))\"\n")
    with pytest.raises(ConfigError, match="a string would be evaluated"):
        load_hyperparams(path, "ppo", SPREAD, algo_class=PPO)
    assert not (tmp_path / "marker").exists()


def test_s5_activation_fn_by_name_from_an_allow_list(tmp_path: Path) -> None:
    path = write_config(tmp_path, "  policy_kwargs: {activation_fn: os.system}\n")
    with pytest.raises(ConfigError, match=re.escape("'os.system' is not allowed")):
        load_hyperparams(path, "ppo", SPREAD, algo_class=PPO)
    path = write_config(tmp_path, "  policy_kwargs: {activation_fn: nn.Tanh}\n")
    hyperparams, saved = load_hyperparams(path, "ppo", SPREAD, algo_class=PPO)
    assert hyperparams["policy_kwargs"]["activation_fn"] is th.nn.Tanh
    assert saved["policy_kwargs"]["activation_fn"] == "nn.Tanh"


# ------------------------------------------------------------------------------------------------ S6
def add_member(src: Path, dst: Path, name: str, n_mib: int, fill_byte: bytes = b"\0") -> Path:
    """Copy a zip and add (or replace) a member of ``n_mib`` MiB of one byte, written in streaming mode."""
    with zipfile.ZipFile(src) as archive:
        contents = {n: archive.read(n) for n in archive.namelist() if n != name}
    with zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as archive:
        for n, content in contents.items():
            archive.writestr(n, content)
        with archive.open(name, "w", force_zip64=True) as member:
            chunk = fill_byte * 2**20
            for _ in range(n_mib):
                member.write(chunk)
    return dst


def test_s6_zip_bomb_members_are_refused_by_size(clean: tuple[Path, np.ndarray, np.ndarray], tmp_path: Path) -> None:
    path, obs, expected = clean
    bomb = add_member(path, tmp_path / "bomb.zip", "data", 80, b" ")  # JSON whitespace, 80 MiB, ~80 KB compressed
    assert bomb.stat().st_size < 2**20
    tracemalloc.start()
    try:
        with pytest.raises(UnsafeModelFileError, match="'data' is larger than"):
            sb3_marl.load(bomb, device="cpu")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 16 * 2**20, f"{peak} bytes allocated: the member was read"

    from sb3_marl.safe_load import load_zip_safely

    tensors = add_member(path, tmp_path / "tensors.zip", "pytorch_variables.pth", 20)
    with pytest.raises(UnsafeModelFileError, match=re.escape("'pytorch_variables.pth' is larger than")):
        load_zip_safely(tensors, PPO, device="cpu", max_member_bytes=8 * 2**20)

    # Members the loader does not need are never read, however big.
    extra = add_member(path, tmp_path / "extra.zip", "notes.bin", 80)
    np.testing.assert_array_equal(predict(sb3_marl.load(extra, device="cpu"), obs), expected)


def test_s6_foreign_sb3_zip_needs_unsafe(clean: tuple[Path, np.ndarray, np.ndarray], tmp_path: Path) -> None:
    _, obs, _ = clean
    env = make_vec_env(SPREAD, n_envs=1, seed=0, env_kwargs={"N": 2, "max_cycles": 10})
    model = PPO("MlpPolicy", env, n_steps=32, batch_size=32, seed=0, device="cpu")
    model.save(tmp_path / "plain")
    with pytest.raises(UnsafeModelFileError, match=re.escape("no sb3_marl.json member")) as err:
        sb3_marl.load(tmp_path / "plain.zip", device="cpu")
    assert "unsafe=True" in str(err.value) and "--unsafe-load" in str(err.value)
    loaded = sb3_marl.load(tmp_path / "plain.zip", device="cpu", unsafe=True, algo="ppo")
    np.testing.assert_array_equal(predict(loaded, obs), predict(model, obs))
    env.close()


def test_s6_cli_refuses_a_foreign_zip_unless_unsafe_load(tmp_path: Path) -> None:
    env = make_vec_env(SPREAD, n_envs=1, seed=0)
    PPO("MlpPolicy", env, n_steps=32, batch_size=32, seed=0, device="cpu").save(tmp_path / "plain")
    env.close()
    cmd = [sys.executable, "enjoy.py", "--algo", "ppo", "--env", SPREAD, "--model", str(tmp_path / "plain.zip"), "-n", "25"]
    environ = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}
    refused = subprocess.run(cmd, cwd=ROOT, env=environ, capture_output=True, text=True, timeout=300)
    assert refused.returncode == 2 and "--unsafe-load" in refused.stderr, refused.stderr[-2000:]
    allowed = subprocess.run([*cmd, "--unsafe-load"], cwd=ROOT, env=environ, capture_output=True, text=True, timeout=300)
    assert allowed.returncode == 0 and "Episodes: 1" in allowed.stdout, allowed.stderr[-2000:]


# ------------------------------------------------------------------------------------------- round trips
def small_model(algo: str, env: Any) -> Any:
    kwargs: dict[str, Any] = {"seed": 0, "device": "cpu", "policy_kwargs": {"net_arch": [16]}}
    if algo in ON_POLICY:
        kwargs.update(n_steps=32, **({} if algo == "a2c" else {"batch_size": 32, "n_epochs": 1}))
    else:
        kwargs.update(learning_starts=32, buffer_size=1000, batch_size=32)
    if algo == "ppo_lstm":
        kwargs["policy_kwargs"] = {"net_arch": [16], "lstm_hidden_size": 8}
    return get_algo(algo)("MlpLstmPolicy" if algo == "ppo_lstm" else "MlpPolicy", env, **kwargs)


@pytest.mark.parametrize("algo", ALL_SAVED_ALGOS)
def test_every_saved_algorithm_round_trips_through_the_safe_loader(tmp_path: Path, algo: str) -> None:
    env_kwargs = {"N": 2, "max_cycles": 10, "continuous_actions": needs_continuous_actions(algo)}
    env = make_vec_env(SPREAD, n_envs=1, seed=0, env_kwargs=env_kwargs)
    model = small_model(algo, env)
    model.learn(64)
    path = save_model(model, tmp_path / algo)
    obs = np.concatenate([env.reset() for _ in range(3)])
    safe = sb3_marl.load(path, device="cpu")
    unsafe = sb3_marl.load(path, device="cpu", unsafe=True)
    assert type(safe) is type(model)
    np.testing.assert_array_equal(predict(safe, obs), predict(model, obs))
    np.testing.assert_array_equal(predict(unsafe, obs), predict(model, obs))
    for key in ("policy_class", "observation_space", "action_space", "num_timesteps", "_last_obs", "train_freq"):
        assert repr(getattr(safe, key, None)) == repr(getattr(unsafe, key, None)), key
    assert safe.lr_schedule(0.3) == unsafe.lr_schedule(0.3)
    safe.set_env(env)
    safe.learn(32, reset_num_timesteps=False)
    env.close()


@pytest.mark.parametrize(
    ("algo_class", "noise"),
    [
        (DDPG, NormalActionNoise(np.zeros(5), 0.3 * np.ones(5))),
        (TD3, OrnsteinUhlenbeckActionNoise(np.zeros(5), 0.2 * np.ones(5), theta=0.1)),
        (TD3, VectorizedActionNoise(NormalActionNoise(np.zeros(5), 0.1 * np.ones(5)), n_envs=2)),
    ],
)
def test_action_noise_and_linear_schedules_round_trip(tmp_path: Path, algo_class: Any, noise: Any) -> None:
    env = make_vec_env(SPREAD, n_envs=1, seed=0, env_kwargs={"N": 2, "max_cycles": 10, "continuous_actions": True})
    model = algo_class(
        "MlpPolicy",
        env,
        action_noise=noise,
        learning_rate=LinearSchedule(1e-3, 0.0, 1.0),
        learning_starts=16,
        batch_size=16,
        seed=0,
        device="cpu",
        policy_kwargs={"net_arch": [16]},
    )
    model.learn(48)
    path = save_model(model, tmp_path / "model")
    safe, unsafe = sb3_marl.load(path, device="cpu"), sb3_marl.load(path, device="cpu", unsafe=True)
    assert type(safe.action_noise) is type(model.action_noise)  # SB3 vectorizes a single noise over the slots
    assert repr(safe.action_noise) == repr(unsafe.action_noise)
    assert safe.lr_schedule(0.25) == unsafe.lr_schedule(0.25) == model.lr_schedule(0.25)
    env.close()


def test_ppo_clip_range_schedule_round_trips(tmp_path: Path) -> None:
    env = make_vec_env(SPREAD, n_envs=1, seed=0, env_kwargs={"N": 2, "max_cycles": 10})
    schedule = LinearSchedule(0.3, 0.1, 0.5)
    model = PPO("MlpPolicy", env, n_steps=32, batch_size=32, n_epochs=1, clip_range=schedule, clip_range_vf=0.2, device="cpu")
    path = save_model(model, tmp_path / "ppo")
    safe: Any = sb3_marl.load(path, device="cpu")
    clip_range: Any = model.clip_range
    assert [safe.clip_range(p) for p in (1.0, 0.7, 0.2)] == [clip_range(p) for p in (1.0, 0.7, 0.2)]
    assert safe.clip_range_vf(0.5) == 0.2
    env.close()


@pytest.mark.parametrize(
    "space",
    [
        spaces.Box(-np.inf, np.inf, (4,), np.float32),
        spaces.Box(np.array([0.0, -1.0]), np.array([1.0, 2.5]), dtype=np.float64),
        spaces.Discrete(5, start=1),
        spaces.MultiDiscrete([3, 4]),
        spaces.MultiBinary(6),
        spaces.Dict({"pos": spaces.Box(-1, 1, (2,), np.float32), "id": spaces.Discrete(3)}),
        spaces.Tuple((spaces.Discrete(2), spaces.Box(0, 1, (1,), np.float32))),
    ],
)
def test_json_to_space_inverts_space_to_json(space: spaces.Space) -> None:
    rebuilt = json_to_space(json.loads(json.dumps(space_to_json(space))))
    assert rebuilt == space and repr(rebuilt) == repr(space)


def test_train_i_reads_buffer_npz_and_refuses_pickles_unless_unsafe_load(tmp_path: Path) -> None:
    environ = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}
    small = ["-params", "n_envs:1", "learning_starts:32", "buffer_size:500", "--env-kwargs", "N:2", "max_cycles:10"]

    def train(*args: str) -> subprocess.CompletedProcess[str]:
        cmd = [sys.executable, "train.py", "--algo", "dqn", "--env", SPREAD, "-n", "64", "--seed", "0", *small, *args]
        return subprocess.run(cmd, cwd=ROOT, env=environ, capture_output=True, text=True, timeout=300)

    first = train("-f", str(tmp_path / "a"), "--save-replay-buffer")
    assert first.returncode == 0, first.stderr[-2000:]
    run = tmp_path / "a" / "dqn" / "mpe2-simple_spread_v3_1"
    assert (run / "replay_buffer.npz").is_file() and not (run / "replay_buffer.pkl").exists()
    again = train("-f", str(tmp_path / "b"), "-i", str(run / "mpe2-simple_spread_v3.zip"))
    assert again.returncode == 0 and "Loading replay buffer" in again.stdout, again.stderr[-2000:]

    (run / "replay_buffer.npz").unlink()
    (run / "replay_buffer.pkl").write_bytes(cloudpickle.dumps(Payload(tmp_path / "marker")))
    refused = train("-f", str(tmp_path / "c"), "-i", str(run / "mpe2-simple_spread_v3.zip"))
    assert refused.returncode != 0 and "--unsafe-load" in refused.stderr
    assert not (tmp_path / "marker").exists()


# ------------------------------------------------------------------------- S7: data holds only saved keys
def test_s7_allowed_keys_are_what_save_writes(clean: tuple[Path, np.ndarray, np.ndarray]) -> None:
    from sb3_marl.safe_load_data import saved_attributes

    path, _, _ = clean
    with zipfile.ZipFile(path) as archive:
        saved = set(json.loads(archive.read("data")))
    allowed = saved_attributes(PPO)
    assert saved <= allowed, sorted(saved - allowed)
    assert not allowed & {"env", "device", "policy", "rollout_buffer", "_vec_normalize_env", "_logger", "_custom_logger"}


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("env", "helpers:Evil"),  # SB3 would gymnasium.make it, importing helpers
        ("device", "cuda:3"),
        ("_vec_normalize_env", None),
        ("rollout_buffer", None),
        ("policy", "MlpPolicy"),
        ("not_an_attribute", 1),
    ],
)
def test_s7_keys_save_never_writes_are_refused_by_name(
    clean: tuple[Path, np.ndarray, np.ndarray], tmp_path: Path, key: str, value: Any
) -> None:
    path, _, _ = clean
    bad = rewrite(path, tmp_path / "bad.zip", data=lambda data: data.update({key: value}))
    with pytest.raises(UnsafeModelFileError, match=f"data holds '{key}', which PPO's save never writes"):
        sb3_marl.load(bad, device="cpu")


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("policy_class", "helpers:Evil", "no pickled policy_class"),
        ("observation_space", {"type": "Box"}, "no pickled observation_space"),
        ("rollout_buffer_class", "helpers:Evil", r"data\['rollout_buffer_class'\] is a plain str"),
    ],
)
def test_s7_plain_values_where_save_pickles_a_class_or_space(
    clean: tuple[Path, np.ndarray, np.ndarray], tmp_path: Path, key: str, value: Any, message: str
) -> None:
    path, _, _ = clean
    bad = rewrite(path, tmp_path / "bad.zip", data=lambda data: data.update({key: value}))
    with pytest.raises(UnsafeModelFileError, match=message):
        sb3_marl.load(bad, device="cpu")


def test_s7_the_zip_does_not_choose_the_tensorboard_folder(clean: tuple[Path, np.ndarray, np.ndarray], tmp_path: Path) -> None:
    path, obs, expected = clean
    bad = rewrite(path, tmp_path / "bad.zip", data=lambda data: data.update(tensorboard_log=str(tmp_path / "elsewhere")))
    model = sb3_marl.load(bad, device="cpu")
    assert model.tensorboard_log is None
    np.testing.assert_array_equal(predict(model, obs), expected)
    assert sb3_marl.load(bad, device="cpu", tensorboard_log=str(tmp_path / "tb")).tensorboard_log == str(tmp_path / "tb")


# ---------------------------------------------------------------------- S8: sizes checked before building
@pytest.mark.parametrize(
    ("policy_kwargs", "message"),
    [
        ({"net_arch": [40000, 40000]}, "sets 40000, more numbers than policy.pth can hold"),
        ({"net_arch": {"pi": [1500, 1500], "vf": [16]}}, "implies at least"),
        ({"net_arch": "wide"}, "is not a list of layer widths"),
        ({"net_arch": [16], "features_extractor_kwargs": {"features_dim": 10**9}}, "sets 1000000000"),
    ],
)
def test_s8_networks_larger_than_the_tensors_are_not_built(
    clean: tuple[Path, np.ndarray, np.ndarray], tmp_path: Path, policy_kwargs: dict[str, Any], message: str
) -> None:
    path, _, _ = clean
    bad = rewrite(path, tmp_path / "bad.zip", data=lambda data: data.update(policy_kwargs=policy_kwargs))
    tracemalloc.start()
    try:
        with pytest.raises(UnsafeModelFileError, match=re.escape(message)):
            sb3_marl.load(bad, device="cpu")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 16 * 2**20


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [("n_steps", 10**12, "more than this machine's"), ("n_envs", 0, "not a positive integer"), ("n_steps", "32", "not a")],
)
def test_s8_buffers_are_checked_before_they_are_built(
    clean: tuple[Path, np.ndarray, np.ndarray], tmp_path: Path, key: str, value: Any, message: str
) -> None:
    path, _, _ = clean
    bad = rewrite(path, tmp_path / "bad.zip", data=lambda data: data.update({key: value}))
    with pytest.raises(UnsafeModelFileError, match=message):
        sb3_marl.load(bad, device="cpu")


def test_s8_the_members_read_share_one_budget(clean: tuple[Path, np.ndarray, np.ndarray]) -> None:
    from sb3_marl.safe_load import load_zip_safely

    path, _, _ = clean
    with pytest.raises(UnsafeModelFileError, match=r"add up to \d+ bytes uncompressed, over the 10000-byte budget"):
        load_zip_safely(path, PPO, device="cpu", max_total_bytes=10_000)


def test_s8_each_tensor_member_is_held_once(tmp_path: Path) -> None:
    """Python-side allocations while loading stay within 2.5x the tensor members (SB3 reading a zip copy: 3x and more)."""
    env = make_vec_env(SPREAD, n_envs=1, seed=0, env_kwargs={"N": 2, "max_cycles": 10})
    model = PPO("MlpPolicy", env, n_steps=32, batch_size=32, device="cpu", policy_kwargs={"net_arch": [1024, 1024]})
    path = save_model(model, tmp_path / "wide")
    env.close()
    with zipfile.ZipFile(path) as archive:
        tensors = sum(info.file_size for info in archive.infolist() if info.filename.endswith(".pth"))
    sb3_marl.load(path, device="cpu")  # imports done
    tracemalloc.start()
    try:
        sb3_marl.load(path, device="cpu")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert tensors > 8 * 2**20 and peak < 2.5 * tensors, (peak, tensors)


# ------------------------------------------------------------------------ S9: the metadata's allow-list
def set_vec_env(key: str, value: Any) -> Any:
    return lambda meta: meta["vec_env_kwargs"].update({key: value})


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (set_vec_env("monitor_dir", "/tmp"), "'monitor_dir' is not a VecEnv option"),
        (set_vec_env("num_cpus", 64), "'num_cpus' is not a VecEnv option"),
        (set_vec_env("native", True), "'native' is not a VecEnv option"),
        (set_vec_env("agent_death", "explode"), "'explode' is not one of"),
        (lambda meta: meta["env_kwargs"].update(render_mode="human"), "render_mode is chosen when the env is built"),
        (lambda meta: meta.update(env_kwargs=["N", 2]), "not a mapping of env keyword arguments"),
        (lambda meta: meta.update(algo="os.system"), "algo 'os.system' is not a registered algorithm"),
        (lambda meta: meta.update(layout={"agents": "all"}), "malformed agent layout"),
        (lambda meta: meta.update(observation_space={"type": "Box", "shape": [3]}), "malformed space description"),
        (lambda meta: meta.update(num_timesteps="many"), "num_timesteps: 'many' is not a int"),
    ],
)
def test_s9_metadata_fields_pass_an_allow_list(
    clean: tuple[Path, np.ndarray, np.ndarray], tmp_path: Path, edit: Any, message: str
) -> None:
    from sb3_marl.saving import read_metadata

    path, _, _ = clean
    bad = rewrite(path, tmp_path / "bad.zip", metadata=edit)
    for read in (read_metadata, lambda p: sb3_marl.load(p, device="cpu")):
        with pytest.raises(UnsafeModelFileError, match=re.escape(message)):
            read(bad)


def test_s9_unknown_metadata_fields_are_dropped(clean: tuple[Path, np.ndarray, np.ndarray], tmp_path: Path) -> None:
    from sb3_marl.saving import read_metadata

    path, _, _ = clean
    extra = rewrite(path, tmp_path / "extra.zip", metadata=lambda meta: meta.update(note="hello"))
    metadata = read_metadata(extra)
    assert metadata is not None and "note" not in metadata and metadata["algo"] == "ppo"


def test_s9_every_field_save_model_writes_is_kept(clean: tuple[Path, np.ndarray, np.ndarray]) -> None:
    """Unknown fields are dropped, so a field added to ``build_metadata`` must be added to ``check_metadata`` too:
    every field of the member ``save_model`` writes comes back from the check, unchanged."""
    from sb3_marl.safe_load_metadata import check_metadata

    path, _, _ = clean
    with zipfile.ZipFile(path) as archive:
        written = json.loads(archive.read(METADATA_MEMBER))
    assert {"env_id", "env_kwargs", "layout", "team", "versions", "objects"} <= set(written)
    checked = check_metadata(written, path)
    assert sorted(set(written) - set(checked)) == [], "fields build_metadata writes that check_metadata drops"
    assert {key: checked[key] for key in written} == written


def test_s9_make_env_for_does_not_let_metadata_choose_files(tmp_path: Path) -> None:
    from sb3_marl.saving import make_env_for

    for options in ({"monitor_dir": str(tmp_path / "monitor")}, {"num_cpus": 8}, {"native": False}):
        with pytest.raises(UnsafeModelFileError, match="is not a VecEnv option"):
            make_env_for({"env_id": SPREAD, "env_kwargs": {"N": 2}, "vec_env_kwargs": options})
    assert not (tmp_path / "monitor").exists()
    env = make_env_for({"env_id": SPREAD, "env_kwargs": {"N": 2}, "vec_env_kwargs": {"agent_death": "error"}})
    assert env.num_envs == 2
    env.close()


# ------------------------------------------------------------------------------- S10: broken files say so
def test_s10_broken_files_say_they_are_broken(clean: tuple[Path, np.ndarray, np.ndarray], tmp_path: Path) -> None:
    from sb3_marl.safe_load import BrokenModelFileError
    from sb3_marl.saving import read_metadata

    path, _, _ = clean
    raw = path.read_bytes()
    with zipfile.ZipFile(path) as archive:
        info = archive.getinfo("policy.pth")
    corrupt = bytearray(raw)
    corrupt[info.header_offset + 30 + len(info.filename) + len(info.extra) + info.compress_size // 2] ^= 0xFF
    cases = {
        "cut.zip": (raw[: len(raw) // 2], "is not a valid zip file (truncated or corrupted download?)"),
        "cut_end.zip": (raw[:-10], "is not a valid zip file (truncated or corrupted download?)"),
        "crc.zip": (bytes(corrupt), "is not a valid zip file (truncated or corrupted download?): Bad CRC-32"),
        "page.zip": (b"<html>404</html>", "is not a zip file (it starts with b'<htm')"),
        "empty.zip": (b"", "is not a zip file (it is empty)"),
        "nothing.zip": (b"PK\x05\x06" + b"\0" * 18, "is an empty zip"),
    }
    for name, (content, message) in cases.items():
        (tmp_path / name).write_bytes(content)
        for read in (read_metadata, lambda p: sb3_marl.load(p, device="cpu")):
            if name == "crc.zip" and read is read_metadata:
                continue  # the metadata member itself is intact
            with pytest.raises(BrokenModelFileError, match=re.escape(message)) as err:
                read(tmp_path / name)
            assert "unsafe" not in str(err.value), name
