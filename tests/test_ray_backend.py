"""D4: the optional Ray Tune backend runs the grid's trainable, and a trial that dies after its first checkpoint is
restarted by Ray and resumes from that checkpoint (slow: starts a local Ray; needs the ``ray`` extra)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sb3_marl.experiments.cli import main
from sb3_marl.experiments.core.distributed import run_dir
from sb3_marl.experiments.core.ray_backend import FAIL_ONCE_ENV
from sb3_marl.experiments.table2.grid import build_table2_grid as build_grid
from sb3_marl.registry import ALGOS

pytestmark = pytest.mark.slow


def test_d4_ray_grid_retries_and_resumes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("ray.tune", reason="the Ray backend is an extra: pip install -e '.[ray]'")
    monkeypatch.setenv(FAIL_ONCE_ENV, "1")  # every trial's first attempt dies after its first checkpoint
    monkeypatch.setenv("RAY_USAGE_STATS_ENABLED", "0")
    results = tmp_path / "results"
    argv = ["table2", "--algos", "iql", "--scenarios", "2v2", "--seeds", "2", "--timesteps", "2048"]
    argv += ["--eval-episodes", "20", "--results", str(results), "--ray", "--save-freq", "512", "--max-failures", "2"]
    assert main(argv) == 0
    specs, _ = build_grid(["iql"], ["2v2"], range(2), set(ALGOS), 2048, 20)
    for spec in specs:
        folder = run_dir(results, spec)
        result = json.loads((folder / "result.json").read_text())
        assert (folder / ".ray_failed_once").exists()  # the first attempt was killed
        assert result["timesteps"] == 2048 and result["resumed_from"] > 0  # the restart resumed, it did not start over
    assert "2v2" in (results / "table2.md").read_text()
