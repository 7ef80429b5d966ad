"""
The Table 3 grid: team runs (``train.py --algo teams``, :mod:`sb3_marl.experiments.table3.run_teams`) in
``<results>/runs/teams_<method>_<scenario>_s<seed>/``, whose budget counts defender agent-steps as Table 2's runs do,
and the Table 2 runs a row reads (its warm start, its rule-attacker row).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

from sb3_marl.config import INIT_ACTOR_KEY
from sb3_marl.experiments.core.flags import GridFlags
from sb3_marl.experiments.core.grid import TRAINING_WINDOW, Grid, RunSpec, build_grid, kv_items
from sb3_marl.experiments.core.runner import read_result, runs_folder
from sb3_marl.experiments.table2.grid import SCENARIOS
from sb3_marl.experiments.table3.rows import TABLE3_METHODS, TEAM_ROWS, WARM_STARTS
from sb3_marl.team_evaluation import teams_env_id

#: Defender agent-steps of a run when ``--timesteps`` is not given (Table 2's zoo configs: 1M).
DEFAULT_DEFENDER_STEPS = 1_000_000


def shared_timesteps(scenario: str, defender_steps: int) -> int:
    """
    :param scenario: ``<N>v<M>``
    :param defender_steps: agent-steps of the defenders (the unit of the Table 2 runs)
    :return: agent-steps of the shared env that give the defenders that many (``defender_steps / M x (N + M)``)
    """
    n, m = (int(x) for x in scenario.split("v"))
    return math.ceil(defender_steps / m) * (n + m)


def table2_method(method: str) -> str:
    """:return: the Table 2 method of a Table 3 row's rule-attacker row (and warm start): the row's own name, or the
    method its defenders start from"""
    return WARM_STARTS.get(method, method)


def table2_zip(table2_results: Path, method: str, scenario: str, seed: int) -> Path:
    """
    :param table2_results: the Table 2 results folder
    :param method: the Table 2 method (``maddpg_tuned``)
    :param scenario: ``<N>v<M>``
    :param seed: the seed
    :return: the final defenders' zip of that Table 2 run (absolute)
    :raises FileNotFoundError: without a finished run or its zip, naming the Table 2 command that makes it
    """
    run_dir = runs_folder(table2_results) / f"{method}_{scenario}_s{seed}"
    result = read_result(run_dir)
    path = run_dir / str(result.get("model_path", "")) if result is not None else None
    if path is None or not path.is_file():
        what = f"{run_dir}/result.json" if result is None else f"its model {path}"
        raise FileNotFoundError(
            f"the defenders' warm start needs the finished Table 2 run {method}_{scenario}_s{seed} (no {what}): run "
            f"`python -m sb3_marl.experiments table2 --algos {method} --scenarios {scenario} --seeds {seed + 1} "
            f"--results {table2_results}` first, or pass its results folder with --table2-results"
        )
    return path.resolve()


@dataclass(frozen=True)
class TeamRunSpec(RunSpec):
    """
    A Table 3 run (``--algo teams``); ``timesteps`` counts defender agent-steps, as the Table 2 runs do.

    :param table2_results: the Table 2 results folder (rows of :data:`WARM_STARTS` read their warm start there;
        ``None``: ``results``)
    """

    table2_results: Path | None = None

    module: ClassVar[str] = "sb3_marl.experiments.table3.run_teams"
    env_id_of = staticmethod(teams_env_id)  # the learned-attacker id of the scenario

    def init_actor_from(self) -> Path | None:
        """:return: the zip the defenders' actor starts from (rows of :data:`WARM_STARTS`), else None
        :raises FileNotFoundError: if that Table 2 run has not finished"""
        if self.row.name not in WARM_STARTS:
            return None
        results = self.table2_results if self.table2_results is not None else Path("results")
        return table2_zip(results, WARM_STARTS[self.row.name], self.scenario, self.seed)

    @property
    def name(self) -> str:
        """Run folder name: ``teams_<method>_<scenario>_s<seed>`` (apart from the Table 2 runs)."""
        return f"teams_{self.row.name}_{self.scenario}_s{self.seed}"

    def argv(self, out: Path) -> list[str]:
        """:return: arguments of ``python -m sb3_marl.experiments.table3.run_teams``"""
        argv = RunSpec.argv(self, out)
        if "-n" in argv:
            argv = argv[: argv.index("-n")] + argv[argv.index("-n") + 2 :]
        steps = self.timesteps if self.timesteps is not None else DEFAULT_DEFENDER_STEPS
        init = self.init_actor_from()
        if init is not None:
            item = kv_items({f"defender.{INIT_ACTOR_KEY}": str(init)})
            argv = (
                [*argv[: argv.index("-params") + 1], *item, *argv[argv.index("-params") + 1 :]]
                if "-params" in argv
                else [*argv, "-params", *item]
            )
        return [*argv, "-n", str(shared_timesteps(self.scenario, steps))]


#: Table 3's grid.
TEAMS = Grid(TEAM_ROWS, SCENARIOS, TeamRunSpec)


def build_team_grid(
    methods: Sequence[str],
    scenarios: Sequence[str],
    seeds: Sequence[int],
    timesteps: int | None = None,
    eval_episodes: int = 1000,
    window: int = TRAINING_WINDOW,
    table2_results: Path | None = None,
) -> list[TeamRunSpec]:
    """:return: every (method, scenario, seed) team run, seed-major, methods in the given order (``table2_results``:
    where warm-started rows find their Table 2 runs)"""
    specs, _ = build_grid(
        TEAMS,
        methods,
        scenarios,
        seeds,
        lambda row, scenario, seed: TeamRunSpec(row, scenario, seed, timesteps, eval_episodes, window, table2_results),
        given_order=True,
        check_scenarios=False,
    )
    return specs


def rule_results(
    table2_results: Path, methods: Sequence[str], scenarios: Sequence[str], seeds: Sequence[int]
) -> list[dict[str, Any]]:
    """
    :param table2_results: the Table 2 results folder
    :return: the finished Table 2 runs of those methods (:func:`table2_method`), scenarios and seeds (``result.json``
        with ``paper_name`` = the Table 3 method; missing ones skipped)
    """
    found = []
    for seed in seeds:
        for scenario in scenarios:
            for method in methods:
                result = read_result(runs_folder(table2_results) / f"{table2_method(method)}_{scenario}_s{seed}")
                if result is not None:  # a warm-started row's rule row is the Table 2 method it starts from
                    found.append({**result, "paper_name": method})
    return found


#: The flags that choose the runs of the grid.
FLAGS = GridFlags(
    TEAMS,
    (6, "seeds 0..K-1 (the paper has 6)"),
    ("--methods", TABLE3_METHODS, "methods"),
    ("--timesteps", "defender agent-steps per run (default 1M, as Table 2)"),
    "results folder (team runs in <results>/runs)",
    (1000, "episodes of each deterministic evaluation"),
    window=True,
    jobs=False,
)
