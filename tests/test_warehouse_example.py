"""``examples/warehouse_maddpg.py`` with a tiny budget: trains, evaluates beside straight_line, writes a GIF."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest
from PIL import Image

ROOT = Path(__file__).resolve().parents[1]


def test_warehouse_maddpg_example(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    spec = importlib.util.spec_from_file_location("example_warehouse_maddpg", ROOT / "examples" / "warehouse_maddpg.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    result = module.main(["--timesteps", "1500", "--episodes", "4", "--out", str(tmp_path)])
    assert Path(result["model"]).is_file() and Path(result["model"]).parent == tmp_path
    for name in ("trained", "straight_line"):
        summary = result[name]
        assert summary["episodes"] == 4 and summary["mean_length"] == 25.0
        assert 0.0 < summary["D_ep"] < 60.0 and 0.0 <= summary["arrival_rate"] <= 1.0
        assert summary["collisions_shelf"] >= 0.0
    assert result["straight_line"]["D_ep"] < 12.0  # the scripted controller reaches its targets
    gif = Path(result["gif"])
    assert gif.read_bytes()[:6] in (b"GIF87a", b"GIF89a")
    with Image.open(gif) as image:
        assert image.n_frames == result["frames"] >= 25  # one frame per step of the 25-step episode
        assert image.size[0] >= 100 and image.size[1] >= 100
    out = capsys.readouterr().out  # a line as each step starts
    for phase in ("training MADDPG for 1500 agent-steps", "evaluating it and straight_line on 4 episodes", "rendering one"):
        assert phase in out, phase
