"""The throughput benchmark runs and reports its figures (the 10% bar itself is measured by running the script)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_benchmark_reports_three_rates_and_the_ratio() -> None:
    spec = importlib.util.spec_from_file_location("vec_env_throughput", ROOT / "benchmarks" / "vec_env_throughput.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    result = module.main(["--seconds", "0.2", "--rounds", "1"])
    for key in ("raw_agent_steps_per_s", "stock_supersuit_agent_steps_per_s", "adapter_agent_steps_per_s"):
        assert result[key] > 0
    expected = result["adapter_agent_steps_per_s"] / result["stock_supersuit_agent_steps_per_s"]
    assert abs(result["ratio_adapter_over_stock"] - expected) < 1e-3
