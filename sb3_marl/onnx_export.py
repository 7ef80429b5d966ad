"""
Export the decentralized actor of a saved model to ONNX, for running it on a robot without Python RL libraries.

``python -m sb3_marl.export PATH.zip --onnx actor.onnx [--opset 17]`` (see :mod:`sb3_marl.cli.export`), or from Python::

    from sb3_marl.onnx_export import export_onnx  # also importable from sb3_marl.export
    export_onnx("logs/ppo/run_1/model.zip", "actor.onnx")

The policies of this package are parameter-shared and act per agent on that agent's own observation, so the graph
is the single-agent actor: input ``obs`` (float32, ``(batch, *obs_shape)``, dynamic batch axis; one row per agent),
output ``action``, equal to ``model.predict(obs, deterministic=True)[0]`` (SB3's export guide, with the
post-processing of ``predict`` inside the graph). A JSON file next to the ONNX file (``actor.onnx.json``) records
the spaces, the algorithm and the scenario (env id, env kwargs, agent layout) the model was trained on.

Observation normalization done outside the policy (``VecNormalize``) is not part of the graph: apply the saved
statistics before feeding observations.
"""

from __future__ import annotations

import importlib.metadata
import json
import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_marl.onnx_actor import ExportError, actor_module, build_actor
from sb3_marl.registry import UnknownAlgoError, algo_name
from sb3_marl.saving import load, read_metadata, space_to_json
from sb3_marl.vec_env.layout import AgentLayout

__all__ = [
    "ExportError",
    "actor_module",
    "export_onnx",
    "max_abs_difference",
    "metadata_path",
    "onnx_predict",
    "sample_observations",
]

INPUT_NAME = "obs"
OUTPUT_NAME = "action"
FORMAT_VERSION = 1


def metadata_path(onnx_path: str | Path) -> Path:
    """:return: the JSON file written next to an exported ONNX file (``actor.onnx`` -> ``actor.onnx.json``)"""
    onnx_path = Path(onnx_path)
    return onnx_path.with_name(onnx_path.name + ".json")


def _finite_json(value: Any) -> Any:
    """Replace the non-finite floats of JSON data by strings ("inf", "-inf", "nan"): strict JSON parsers reject them."""
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, dict):
        return {k: _finite_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite_json(v) for v in value]
    return value


def _scenario(model: BaseAlgorithm, saved: dict[str, Any] | None) -> dict[str, Any]:
    """The scenario the model was trained on: from the zip's metadata, else from the model's VecEnv."""
    if saved is not None:
        keys = ("env_id", "env_kwargs", "vec_env_kwargs", "n_agents", "layout")
        return {key: saved.get(key) for key in keys} | {"num_timesteps": saved.get("num_timesteps")}
    env = model.get_env()
    scenario = getattr(env, "scenario", {}) if env is not None else {}
    layout = getattr(env, "layout", None) if env is not None else None
    return {
        "env_id": scenario.get("env_id"),
        "env_kwargs": scenario.get("env_kwargs", {}),
        "vec_env_kwargs": scenario.get("vec_env_kwargs", {}),
        "n_agents": layout.n_agents if isinstance(layout, AgentLayout) else None,
        "layout": layout.to_json() if isinstance(layout, AgentLayout) else None,
        "num_timesteps": int(model.num_timesteps),
    }


def _versions() -> dict[str, str]:
    found = {}
    for dist in ("sb3-marl", "stable-baselines3", "torch", "onnx", "onnxruntime"):
        try:
            found[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            found[dist] = "not installed"
    return found


def export_onnx(
    model_or_path: BaseAlgorithm | str | Path,
    path: str | Path,
    opset: int = 17,
    algo: str | None = None,
    unsafe: bool = False,
) -> Path:
    """
    Export the deterministic single-agent actor to ONNX, and write ``<path>.json`` next to it.

    The graph maps ``obs`` (float32, ``(batch, *obs_shape)``, dynamic batch axis: one row per agent) to ``action``,
    equal to ``model.predict(obs, deterministic=True)[0]``: int64 indices for Discrete / MultiDiscrete actions
    (argmax of the logits or Q-values), float32 for Box actions (mean action clipped to the bounds; unscaled from
    [-1, 1] for DDPG / TD3 / SAC and other squashed policies). See :func:`~sb3_marl.onnx_actor.actor_module` for the
    supported policies and the ``onnx_actor()`` / ``actor.predict_actions()`` protocol of custom policies (MADDPG uses
    it).

    The JSON file holds the input and output names, dtypes and shapes, the observation and action spaces, the
    algorithm, the scenario (env id, env kwargs, VecEnv kwargs, agent layout: from the zip's metadata, see
    :func:`sb3_marl.saving.read_metadata`, or from the model's VecEnv) and the versions. Infinite bounds are
    written as the strings ``"inf"`` / ``"-inf"`` (strict JSON).

    :param model_or_path: a model, or a zip saved by :func:`sb3_marl.saving.save_model` (loaded on CPU)
    :param path: the ONNX file to write (parent folders are created)
    :param opset: ONNX opset version (14 or more)
    :param algo: ``--algo`` name, only for zips saved by plain SB3 (no ``sb3_marl.json`` member)
    :param unsafe: load the zip with SB3's pickle-based loader (trusted zips saved by plain SB3)
    :return: the path of the ONNX file
    :raises ExportError: for an unsupported model, naming it and the supported ones, or a folder as ``path``
    """
    if Path(path).is_dir():
        raise ExportError(f"{path} is a folder: give the ONNX file to write, e.g. {Path(path) / 'actor.onnx'}")
    saved: dict[str, Any] | None = None
    source: str | None = None
    if isinstance(model_or_path, BaseAlgorithm):
        model = model_or_path
    else:
        source = str(model_or_path)
        model = load(model_or_path, device="cpu", algo=algo, unsafe=unsafe)
        saved = read_metadata(model_or_path)
    module, how = build_actor(model)
    obs_space = model.observation_space
    device = model.policy.device
    dummy = th.zeros((1, *(obs_space.shape or ())), dtype=th.float32, device=device)
    with th.no_grad():
        example = module(dummy)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with th.no_grad(), warnings.catch_warnings():
        # The TorchScript exporter (no onnxscript dependency) is deprecated in favor of the dynamo one.
        warnings.filterwarnings("ignore", category=DeprecationWarning)
        th.onnx.export(
            module,
            (dummy,),
            str(path),
            dynamo=False,
            input_names=[INPUT_NAME],
            output_names=[OUTPUT_NAME],
            dynamic_axes={INPUT_NAME: {0: "batch"}, OUTPUT_NAME: {0: "batch"}},
            opset_version=opset,
        )
    try:
        name = saved["algo"] if saved is not None else algo_name(model)
    except UnknownAlgoError:
        name = type(model).__name__.lower()
    metadata = {
        "format": FORMAT_VERSION,
        "onnx": path.name,
        "opset": opset,
        "input": {"name": INPUT_NAME, "dtype": "float32", "shape": ["batch", *(obs_space.shape or ())]},
        "output": {
            "name": OUTPUT_NAME,
            "dtype": str(example.dtype).removeprefix("torch."),
            "shape": ["batch", *example.shape[1:]],
        },
        "observation_space": space_to_json(obs_space),
        "action_space": space_to_json(model.action_space),
        "algo": name,
        "algo_class": type(model).__name__,
        "policy_class": type(model.policy).__name__,
        "actor": how,
        "deterministic": True,
        "source": source,
        **_scenario(model, saved),
        "versions": _versions(),
    }
    metadata_path(path).write_text(json.dumps(_finite_json(metadata), indent=2, sort_keys=True, allow_nan=False) + "\n")
    return path


def sample_observations(space: spaces.Space, n: int, seed: int = 0) -> np.ndarray:
    """
    :param space: a Box observation space
    :param n: number of observations
    :param seed: random seed
    :return: ``(n, *shape)`` float32: uniform within finite bounds, N(0, 1) where unbounded, ``low + |N(0, 1)|`` /
        ``high - |N(0, 1)|`` where bounded on one side
    """
    if not isinstance(space, spaces.Box):
        raise ExportError(f"cannot sample {type(space).__name__} observations: only Box observations are supported")
    rng = np.random.default_rng(seed)
    shape = (n, *space.shape)
    low = np.broadcast_to(np.asarray(space.low, dtype=np.float64), shape)
    high = np.broadcast_to(np.asarray(space.high, dtype=np.float64), shape)
    has_low, has_high = np.isfinite(low), np.isfinite(high)
    safe_low, safe_high = np.where(has_low, low, 0.0), np.where(has_high, high, 0.0)
    normal = rng.standard_normal(shape)
    uniform = safe_low + rng.random(shape) * (safe_high - safe_low)
    obs = np.where(has_low & has_high, uniform, normal)
    obs = np.where(has_low & ~has_high, safe_low + np.abs(normal), obs)
    obs = np.where(~has_low & has_high, safe_high - np.abs(normal), obs)
    return obs.astype(np.float32)


def onnx_predict(onnx_path: str | Path, obs: np.ndarray) -> np.ndarray:
    """
    :param onnx_path: an exported actor
    :param obs: ``(batch, *obs_shape)`` observations
    :return: the actions computed by onnxruntime
    """
    try:
        import onnxruntime as ort
    except ImportError as err:
        raise ImportError("running the ONNX actor needs onnxruntime: pip install 'sb3-marl[export]'") from err
    session = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    return session.run([OUTPUT_NAME], {INPUT_NAME: np.asarray(obs, dtype=np.float32)})[0]


def max_abs_difference(model: BaseAlgorithm, onnx_path: str | Path, obs: np.ndarray) -> float:
    """:return: ``max |onnx(obs) - model.predict(obs, deterministic=True)[0]|``"""
    expected, _ = model.predict(obs, deterministic=True)
    actual = onnx_predict(onnx_path, obs)
    if actual.shape != expected.shape:
        raise ValueError(f"ONNX actions have shape {actual.shape}, predict gives {expected.shape}")
    if actual.size == 0:
        return 0.0
    return float(np.max(np.abs(actual.astype(np.float64) - expected.astype(np.float64))))
