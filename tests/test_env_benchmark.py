"""The env throughput benchmark runs and reports positive figures, with ratios consistent with them."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_env_benchmark_reports_rates_and_ratios() -> None:
    spec = importlib.util.spec_from_file_location("env_throughput", ROOT / "benchmarks" / "env_throughput.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    result = module.main(["--seconds", "0.2", "--rounds", "1", "--copies", "16"])
    assert result["copies"] == 16
    for key in (
        "native_5v3_agent_steps_per_s",
        "native_6v4_agent_steps_per_s",
        "mpe2_raw_agent_steps_per_s",
        "mpe2_supersuit_agent_steps_per_s",
    ):
        assert result[key] > 0
    supersuit_rate = result["mpe2_supersuit_agent_steps_per_s"]
    for name in ("5v3", "6v4"):
        expected = result[f"native_{name}_agent_steps_per_s"] / supersuit_rate
        assert result[f"ratio_native_{name}_over_supersuit_mpe2"] == pytest.approx(expected, rel=1e-3)
