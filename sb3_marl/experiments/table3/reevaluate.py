"""
``python -m sb3_marl.experiments reevaluate RUN_DIR [RUN_DIR ...] --deterministic-action argmax``: evaluate finished
MADDPG runs again with another deterministic action (it does not change training, so the trained model is the same),
on the same episodes and seeds as their ``final_eval``.

The run's ``result.json`` then holds the new evaluation as ``final_eval`` and every evaluation so far under
``final_eval_by_action`` (``softmax`` / ``argmax``), so the table shows which one it used and nothing is lost.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from sb3_marl.experiments.core.run_base import RESULT_FILE, write_json
from sb3_marl.experiments.core.run_one import evaluate_final
from sb3_marl.experiments.core.study import Study
from sb3_marl.maddpg.policies import DETERMINISTIC_ACTIONS

#: The policy's default deterministic action (SPEC 0.2).
DEFAULT_ACTION = "softmax"


def _action_of(block: dict[str, Any]) -> str:
    policy_kwargs = block.get("policy_kwargs") or {}
    return (
        str(policy_kwargs.get("deterministic_action", DEFAULT_ACTION)) if isinstance(policy_kwargs, dict) else DEFAULT_ACTION
    )


def trained_action(result: dict[str, Any]) -> str:
    """:return: the deterministic action of the run's config (``config_yml.policy_kwargs``; of a team run, its teams'
    when they agree, else ``own``), else the default"""
    config = result.get("config_yml") or {}
    teams = config.get("teams")
    if isinstance(teams, dict) and teams:
        actions = {_action_of(block) for block in teams.values() if isinstance(block, dict)}
        return actions.pop() if len(actions) == 1 else "own"
    return _action_of(config)


def reevaluate(run_dir: Path, deterministic_action: str) -> dict[str, Any]:
    """
    :param run_dir: a finished run (``result.json`` with ``model_path``, or a team run's ``model_paths``, and
        ``final_eval``)
    :param deterministic_action: ``softmax`` or ``argmax``
    :return: the updated result (also written to ``result.json``, atomically)
    :raises FileNotFoundError: without ``result.json``
    :raises ValueError: if the run is not a MADDPG run
    """
    import json

    path = run_dir / RESULT_FILE
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no result.json (the run has not finished)")
    result = json.loads(path.read_text())
    previous = result["final_eval"]
    by_action = dict(result.get("final_eval_by_action") or {})
    label = previous.get("deterministic_action") or trained_action(result)
    if isinstance(label, dict):  # a team run's evaluation: team -> action
        actions = set(label.values())
        label = actions.pop() if len(actions) == 1 else "own"
    by_action.setdefault(str(label), previous)
    if deterministic_action not in by_action:
        start = time.time()
        if "model_paths" in result:  # a team run: its attackers against its defenders, every MADDPG zip with the action
            from sb3_marl.experiments.table3.run_teams import evaluate_team_final

            zips = {team: run_dir / path for team, path in result["model_paths"].items()}
            new = evaluate_team_final(
                result["env_id"], zips, int(previous["episodes"]), int(previous["seed"]), deterministic_action
            )
        else:
            new = evaluate_final(
                run_dir / result["model_path"],
                result["env_id"],
                int(previous["episodes"]),
                int(previous["seed"]),
                deterministic_action=deterministic_action,
            )
        new["wall_time_s"] = round(time.time() - start, 3)
        by_action[deterministic_action] = new
    result["final_eval"] = by_action[deterministic_action]
    result["final_eval_by_action"] = by_action
    write_json(path, result)
    return result


def run(args: argparse.Namespace) -> int:
    """
    :param args: parsed ``reevaluate`` arguments
    :return: exit status (1 if a run could not be evaluated)
    """
    failed = 0
    for run_dir in args.runs:
        try:
            result = reevaluate(run_dir, args.deterministic_action)
        except (FileNotFoundError, ValueError, KeyError) as err:
            print(f"reevaluate: {run_dir}: {err}")
            failed += 1
            continue
        line = ", ".join(
            f"{action} MHR {ev['MHR']:.4f} MSR {ev['MSR']:.4f}"
            for action, ev in sorted(result["final_eval_by_action"].items())
        )
        print(f"reevaluate: {run_dir.name}: {line}", flush=True)
    return 1 if failed else 0


class ReevaluateStudy(Study):
    """evaluate finished MADDPG runs again with another deterministic action"""

    name = "reevaluate"

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        """The flags of ``reevaluate``."""
        parser.add_argument("runs", nargs="+", type=Path, help="run folders (each with its result.json)")
        parser.add_argument("--deterministic-action", required=True, choices=list(DETERMINISTIC_ACTIONS), help="the action")

    def run(self, args: argparse.Namespace) -> int:
        """:return: exit status"""
        return run(args)
