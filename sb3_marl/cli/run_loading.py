"""Find a trained run in an rl-zoo log folder and rebuild its env from the zip's metadata."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import yaml
from huggingface_sb3 import EnvironmentName
from rl_zoo3.utils import get_latest_run_id
from stable_baselines3.common.vec_env import VecEnv, VecFrameStack

from sb3_marl.saving import make_env_for, read_metadata


def find_model(
    folder: str, algo: str, env_id: str, exp_id: int = 0, load_best: bool = False, checkpoint: int | None = None
) -> Path:
    """
    :param folder: log folder (``-f``)
    :param algo: ``--algo`` name
    :param env_id: env id
    :param exp_id: run number (0: the latest)
    :param load_best: take ``best_model.zip``
    :param checkpoint: take the checkpoint of step N (``checkpoints/step_<N>/model.zip``; SB3's
        ``rl_model_<N>_steps.zip`` of older runs too)
    :return: the zip path
    """
    name = EnvironmentName(env_id)
    log_path = os.path.join(folder, algo)
    if exp_id == 0:
        exp_id = get_latest_run_id(log_path, name)
        if exp_id == 0:
            raise FileNotFoundError(f"no run of {algo} on {env_id} under {log_path} (train first: python train.py ...)")
    run_dir = Path(log_path) / f"{name}_{exp_id}"
    if load_best:
        path = run_dir / "best_model.zip"
    elif checkpoint is not None:
        path = run_dir / "checkpoints" / f"step_{checkpoint}" / "model.zip"
        if not path.is_file() and (run_dir / f"rl_model_{checkpoint}_steps.zip").is_file():
            path = run_dir / f"rl_model_{checkpoint}_steps.zip"
    else:
        path = run_dir / f"{name}.zip"
    if not path.is_file():
        raise FileNotFoundError(f"no model at {path}")
    return path


def saved_config(model_path: Path) -> dict[str, Any]:
    """:return: the run's ``config.yml`` (read with ``yaml.safe_load``), or ``{}``"""
    run_dir = model_path.parent
    if run_dir.parent.name == "checkpoints":  # <run>/checkpoints/step_<N>/model.zip
        run_dir = run_dir.parent.parent
    name = run_dir.name.rsplit("_", 1)[0]
    config = run_dir / name / "config.yml"
    if not config.is_file():
        return {}
    data = yaml.safe_load(config.read_text())
    return data if isinstance(data, dict) else {}


def env_for_model(
    model_path: Path,
    env_id: str | None = None,
    n_envs: int = 1,
    env_kwargs: dict[str, Any] | None = None,
    seed: int | None = None,
    render_mode: str | None = None,
) -> VecEnv:
    """
    Build the VecEnv a saved model was trained on (env id, env kwargs and VecEnv options from its metadata).

    :param model_path: the zip
    :param env_id: env id (default: the recorded one)
    :param n_envs: env copies
    :param env_kwargs: overrides of the recorded env kwargs
    :param seed: base seed
    :param render_mode: ``rgb_array`` or ``human``
    :return: the VecEnv (frame-stacked as in training)
    """
    metadata = read_metadata(model_path)
    config = saved_config(model_path)
    if metadata is None:  # a checkpoint written by SB3's callback: the run's config.yml holds the scenario
        vec_keys = ("pad_observations", "agent_indicator", "agent_death")
        metadata = {
            "env_kwargs": config.get("env_kwargs", {}),
            "vec_env_kwargs": {key: config[key] for key in vec_keys if key in config},
        }
    if env_id is not None:
        metadata = {**metadata, "env_id": env_id}
    env: VecEnv = make_env_for(metadata, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs, render_mode=render_mode)
    frame_stack = config.get("frame_stack")
    if frame_stack:
        env = VecFrameStack(env, int(frame_stack))
    return env
