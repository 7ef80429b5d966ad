"""Rendering of the defense-and-attack game (rgb_array only: no window in tests) and the example that uses it."""

from __future__ import annotations

import importlib.util
import itertools
import os
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest
from pettingzoo.test.render_test import collect_render_results

import envs.defense_attack
from envs.defense_attack import DefenseAttackEnv
from envs.defense_attack.rendering import ATTACKER, BACKGROUND, CAPTURED, SIZE, DefenseAttackRenderer
from sb3_marl import make_vec_env

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "defense_attack_play.py"


def make_env() -> DefenseAttackEnv:
    return DefenseAttackEnv(render_mode="rgb_array", n_attackers=3, n_defenders=2)


def play(seed: int, steps: int) -> list[np.ndarray]:
    """Frames after reset and after each of ``steps`` seeded random steps."""
    env = make_env()
    env.reset(seed=seed)
    for i, agent in enumerate(env.possible_agents):
        env.action_space(agent).seed(seed + i)
    frame = env.render()
    assert frame is not None
    frames = [frame]
    for _ in range(steps):
        env.step({a: env.action_space(a).sample() for a in env.agents})
        frame = env.render()
        assert frame is not None
        frames.append(frame)
    env.close()
    return frames


def assert_frame(frame: object) -> None:
    assert isinstance(frame, np.ndarray)
    assert frame.dtype == np.uint8
    assert frame.ndim == 3 and frame.shape[2] == 3
    assert frame.shape[:2] == (SIZE, SIZE)


def test_frames_are_images_that_change_and_repeat() -> None:
    frames = play(seed=3, steps=5)
    for frame in frames:
        assert_frame(frame)
        assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 4  # background, zone, ring, agents, ...
        assert (frame != np.array(BACKGROUND, dtype=np.uint8)).any(axis=2).mean() > 0.01
    for before, after in itertools.pairwise(frames):
        assert not np.array_equal(before, after)
    again = play(seed=3, steps=5)
    for frame, other in zip(frames, again, strict=True):
        np.testing.assert_array_equal(frame, other)
    assert not np.array_equal(frames[0], play(seed=4, steps=0)[0])


def test_render_twice_at_one_step_gives_the_same_frame() -> None:
    env = make_env()
    env.reset(seed=0)
    env.step({a: env.action_space(a).sample() for a in env.agents})
    first, second = env.render(), env.render()
    assert first is not None and second is not None
    np.testing.assert_array_equal(first, second)


@pytest.mark.parametrize(("flag", "ring"), [("hit", ATTACKER), ("captured", CAPTURED)])
def test_stopped_attacker_is_hollow(flag: str, ring: tuple[int, int, int]) -> None:
    env = make_env()
    env.reset(seed=0)
    env.core.att_pos[0, 0] = [0.5, -0.5]  # away from the other bodies and the status line
    pixels = DefenseAttackRenderer(env.config, "rgb_array")
    x, y = pixels.to_pixels(env.core.att_pos[0, 0])
    radius = round(env.config.agent_radius * pixels.scale)
    active = env.render()
    assert active is not None
    assert tuple(active[y, x]) == ATTACKER  # filled while active

    env.core.stopped[0, 0] = True
    getattr(env.core, flag)[0, 0] = True
    stopped = env.render()
    assert stopped is not None
    assert tuple(stopped[y, x]) == BACKGROUND  # hollow once stopped
    assert tuple(stopped[y, x + radius - 1]) == ring  # red ring for a hit, grey for a capture
    assert tuple(stopped[y, x + radius + 3]) == BACKGROUND


def test_pettingzoo_render_test_rgb_array() -> None:
    """``pettingzoo.test.render_test``'s checks, for rgb_array only (it would open a window for ``human``)."""
    env = envs.defense_attack.env(render_mode="rgb_array", n_attackers=3, n_defenders=2)
    results = collect_render_results(env)
    assert len(results) == 5
    for res in results:
        assert_frame(res)
    env.close()


def test_native_vec_env_renders() -> None:
    venv = make_vec_env("DefenseAttack-2v2-v0", n_envs=2, seed=0, env_kwargs={"render_mode": "rgb_array"})
    venv.reset()
    frame = venv.render()
    assert frame is not None
    assert_frame(frame)
    venv.step(np.stack([venv.action_space.sample() for _ in range(venv.num_envs)]))
    after = venv.render()
    assert after is not None
    assert_frame(after)
    assert not np.array_equal(frame, after)
    venv.close()


def load_example() -> ModuleType:
    spec = importlib.util.spec_from_file_location("example_defense_attack_play", EXAMPLE)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_example_greedy_beats_random_and_writes_a_gif(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    result = load_example().main(["--episodes", "20", "--out", str(tmp_path)])
    out = capsys.readouterr().out  # a line as each step starts
    assert "evaluating random and greedy-intercept defenders on 20 episodes" in out and "rendering 1 greedy" in out
    assert result["random"]["episodes"] == result["greedy"]["episodes"] == 20
    assert result["greedy"]["MHR"] < result["random"]["MHR"]
    gif = Path(result["gif_path"])
    assert gif.parent == tmp_path and gif.exists()
    assert gif.stat().st_size > 1024
