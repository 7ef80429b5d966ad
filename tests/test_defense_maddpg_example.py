"""examples/defense_maddpg.py runs end to end: train, save, reload, evaluate, export to ONNX."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_defense_maddpg_example(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    spec = importlib.util.spec_from_file_location("defense_maddpg", ROOT / "examples" / "defense_maddpg.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    result = module.main(["--timesteps", "3000", "--episodes", "20", "--out", str(tmp_path)])
    assert result["same"] and result["onnx_diff"] < 1e-5
    assert Path(result["model"]).is_file() and Path(result["onnx"]).is_file()
    assert 0.0 <= result["trained"]["MHR"] <= 1.0 and result["trained"]["episodes"] == 20
    out = capsys.readouterr().out  # a line as each step starts
    for phase in ("training MADDPG for 3000 agent-steps", "saving the zip", "evaluating MADDPG and random", "exporting"):
        assert phase in out, phase
