"""
The grid of a study: rows (which ``--algo`` run stands for which method, with which settings) times scenarios times
seeds, each point a :class:`RunSpec` that knows the arguments of its run's subprocess.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Collection, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Generic, TypeVar

#: Episodes of the paper's training-time evaluation (mean of the last 1000 training episodes).
TRAINING_WINDOW = 1000

#: Base seed of the separate deterministic evaluation: env copy ``k`` is seeded ``EVAL_SEED + k``, for every run.
EVAL_SEED = 10_000


@dataclass(frozen=True)
class GridRow:
    """
    :param name: method name as typed on the command line and used in run folder names (``maddpg``, ``iql``, ...)
    :param label: method name as printed in the tables (``MADDPG``, ``IQL``, ...)
    :param algo: ``--algo`` name of the run (a key of ``sb3_marl.registry.ALGOS``)
    :param config: whose configuration it is (``"paper"``, ``"tuned"``, ...)
    :param hyperparams: overrides of the zoo config block (``-params``)
    :param env_kwargs: env kwargs merged over the block's ``env_kwargs``
    :param note: where the configuration comes from
    """

    name: str
    label: str
    algo: str
    config: str
    hyperparams: Mapping[str, Any] = field(default_factory=dict)
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)
    note: str = ""


def kv_items(values: Mapping[str, Any]) -> list[str]:
    """:return: ``key:value`` items for a ``StoreDict`` flag; JSON values are YAML, which the flag parses"""
    return [f"{key}:{json.dumps(value)}" for key, value in values.items()]


@dataclass(frozen=True)
class RunSpec:
    """
    One training run of a grid; a study's subclass says which env id a scenario is (:attr:`env_id_of`).

    :param row: the method
    :param scenario: the scenario (or condition) of the study
    :param seed: the training seed
    :param timesteps: agent-steps to train (``None``: the zoo config's ``n_timesteps``)
    :param eval_episodes: episodes of the deterministic evaluation of the final model
    :param window: training episodes of the paper's evaluation
    """

    row: GridRow
    scenario: str
    seed: int
    timesteps: int | None = None
    eval_episodes: int = 1000
    window: int = TRAINING_WINDOW

    #: The module the runner starts for this run (``python -m <module> <argv>``).
    module: ClassVar[str] = "sb3_marl.experiments.core.run_one"
    #: Env metrics logged per training episode and kept from the final evaluation (empty: the defense game's).
    metrics: ClassVar[tuple[str, ...]] = ()

    @property
    def name(self) -> str:
        """Run folder name: ``<method>_<scenario>_s<seed>``."""
        return f"{self.row.name}_{self.scenario}_s{self.seed}"

    @staticmethod
    def env_id_of(scenario: str) -> str:
        """:return: the env id of a scenario (a study's subclass sets it: ``env_id_of = staticmethod(...)``)"""
        raise NotImplementedError(f"no env id for scenario {scenario!r}: a study's RunSpec says which it is")

    @property
    def env_id(self) -> str:
        """The env id of the scenario."""
        return self.env_id_of(self.scenario)

    def argv(self, out: Path) -> list[str]:
        """
        :param out: the run folder
        :return: arguments of ``python -m <module>``
        """
        argv = [
            "--out",
            str(out),
            "--paper-name",
            self.row.name,
            "--config-label",
            self.row.config,
            "--scenario",
            self.scenario,
            "--eval-episodes",
            str(self.eval_episodes),
            "--window",
            str(self.window),
            "--algo",
            self.row.algo,
            "--env",
            self.env_id,
            "--seed",
            str(self.seed),
            "--eval-freq",
            "-1",
        ]
        if self.timesteps is not None:
            argv += ["-n", str(self.timesteps)]
        if self.row.hyperparams:
            argv += ["-params", *kv_items(self.row.hyperparams)]
        if self.row.env_kwargs:
            argv += ["--env-kwargs", *kv_items(self.row.env_kwargs)]
        if self.metrics:
            argv += ["--metrics", *self.metrics]
        return argv


SpecT = TypeVar("SpecT", bound=RunSpec)


@dataclass(frozen=True)
class Grid(Generic[SpecT]):
    """
    The space a study's runs are drawn from.

    :param rows: method name -> row, in table order
    :param scenarios: the scenarios (or conditions), in table order
    :param spec: the study's :class:`RunSpec` class (built from ``(row, scenario, seed, timesteps, eval_episodes,
        window)``)
    :param also_known: method names that are not rows but are accepted (e.g. heuristics, evaluated without training)
    :param scenario_word: what a scenario is called in flags and error messages (``scenario``, ``condition``)
    :param window: training episodes of a run's moving averages (the paper's evaluation, or the curves)
    """

    rows: Mapping[str, GridRow]
    scenarios: tuple[str, ...]
    spec: type[SpecT]
    also_known: tuple[str, ...] = ()
    scenario_word: str = "scenario"
    window: int = TRAINING_WINDOW

    def check(self, names: Sequence[str], scenarios: Sequence[str] | None = None) -> None:
        """
        :param names: method names
        :param scenarios: scenarios (None: not checked)
        :raises KeyError: naming the unknown ones and the known ones
        """
        known = [*self.rows, *self.also_known]
        unknown = [name for name in names if name not in known]
        if unknown:
            raise KeyError(f"unknown method(s) {unknown}; known: {', '.join(known)}")
        bad = [scenario for scenario in scenarios or () if scenario not in self.scenarios]
        if bad:
            raise KeyError(f"unknown {self.scenario_word}(s) {bad}; known: {', '.join(self.scenarios)}")

    def build(
        self,
        names: Sequence[str],
        scenarios: Sequence[str],
        seeds: Iterable[int],
        registered: Collection[str] | None = None,
        timesteps: int | None = None,
        eval_episodes: int = 1000,
        window: int | None = None,
    ) -> tuple[list[SpecT], list[str]]:
        """
        Every (method, scenario, seed) with the same budget and evaluation (:func:`build_grid`).

        :param names: method names
        :param scenarios: scenarios
        :param seeds: training seeds
        :param registered: the ``--algo`` names that exist (None: every row runs)
        :param timesteps: agent-steps per run (``None``: the zoo config's)
        :param eval_episodes: episodes of the deterministic evaluation
        :param window: training episodes of the paper's evaluation (None: the grid's)
        :return: the runs and the method names left out because their ``--algo`` is not registered
        :raises KeyError: on an unknown method or scenario
        """
        window = self.window if window is None else window

        def make(row: GridRow, scenario: str, seed: int) -> SpecT:
            return self.spec(row, scenario, seed, timesteps, eval_episodes, window)

        return build_grid(self, names, scenarios, seeds, make, registered)


def build_grid(
    grid: Grid[Any],
    names: Sequence[str],
    scenarios: Sequence[str],
    seeds: Iterable[int],
    make: Callable[[GridRow, str, int], SpecT],
    registered: Collection[str] | None = None,
    given_order: bool = False,
    check_scenarios: bool = True,
) -> tuple[list[SpecT], list[str]]:
    """
    Every (method, scenario, seed), seed-major so that an interrupted grid has whole seeds done.

    :param grid: the study's grid
    :param names: method names (rows of ``grid``; its ``also_known`` names are skipped)
    :param scenarios: scenarios
    :param seeds: training seeds
    :param make: ``(row, scenario, seed) -> spec``
    :param registered: the ``--algo`` names that exist (``sb3_marl.registry.ALGOS``; None: every row runs)
    :param given_order: rows in the order of ``names`` (default: the grid's table order)
    :param check_scenarios: refuse scenarios the grid does not have
    :return: the runs and the method names left out because their ``--algo`` is not registered
    :raises KeyError: on an unknown method or scenario
    """
    grid.check(names, scenarios if check_scenarios else None)
    order = [name for name in names if name in grid.rows] if given_order else [name for name in grid.rows if name in names]
    rows = [grid.rows[name] for name in order]
    missing = [row.name for row in rows if registered is not None and row.algo not in registered]
    runs = [make(row, scenario, seed) for seed in seeds for scenario in scenarios for row in rows if row.name not in missing]
    return runs, missing
