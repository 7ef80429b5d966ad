"""
``python -m sb3_marl.experiments.regenerate_reports OUT [--results results]``: rebuild every study report from the
committed ``result.json`` files (and cached evaluations), into ``OUT``, leaving ``--results`` untouched.

The results folder is copied to a temporary folder; each study's aggregation runs there (``--aggregate-only``, or its
``render_markdown`` over the committed JSON), and the Markdown reports are copied to ``OUT`` under their path relative
to the results folder. Nothing is trained or played: a report whose inputs are incomplete is skipped with a line on
stderr. ``diff -r`` of two such folders, made before and after a change of the code, shows what the change did to the
reports.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

from sb3_marl.experiments.core.runner import subprocess_env
from sb3_marl.experiments.osl.large_report import AGGREGATE_COMMAND as LARGE_AGGREGATE_COMMAND

_TABLE3_METHODS = (
    "ddpg maddpg maddpg_tuned maddpg_tuned_warm maddpg_tuned_warm_ab maddpg_tuned_br maddpg_tuned_mix maddpg_tuned_bc "
    "maddpg_tuned_bc_br maddpg_tuned_pg_br maddpg_tuned_bc_pg_br maddpg_tuned_mask_br maddpg_tuned_bc_mask_br "
    "maddpg_tuned_pg maddpg_tuned_bc_mask maddpg_tuned_qf_br maddpg_tuned_qf maddpg_tuned_qf_fw maddpg_tuned_pg_fw "
    "maddpg_tuned_ev_br maddpg_tuned_ev_fw maddpg_tuned_evc_br"
)
_TABLE2_ALGOS = "ac iql vdn ddpg maddpg maddpg_tuned maddpg_2updates iql_tuned vdn_tuned ddpg_tuned"
_OSL_ALGOS = "ppo ppo_av ppo_w avwppo dqn ppo_ego avwppo_ego ppo_odor avwppo_odor surge_cast chemotaxis random sweep"
_OBSTACLES = "obstacles_u0.25 obstacles_u0.5 obstacles_u1.0"

#: (results subfolder, the command's arguments): the commands of the committed reports (``--results`` is added).
COMMANDS: tuple[tuple[str, str], ...] = (
    ("", f"table2 --aggregate-only --seeds 6 --algos {_TABLE2_ALGOS}"),
    ("", f"seeds --aggregate-only --seeds 10 --algos {_TABLE2_ALGOS}"),
    ("", f"table3 --aggregate-only --seeds 6 --methods {_TABLE3_METHODS}"),
    ("", f"crossplay --seeds 6 --methods {_TABLE3_METHODS}"),
    ("", f"osl --aggregate-only --seeds 3 --algos {_OSL_ALGOS}"),
    (
        "",
        "warehouse --aggregate-only --seeds 3 --algos maddpg maddpg_4copies maddpg_tuned maddpg_penalty1 maddpg_geodesic "
        "ippo mappo",
    ),
    ("", LARGE_AGGREGATE_COMMAND),
    ("long_6v4", "table2 --aggregate-only --seeds 2 --algos maddpg_tuned --scenarios 6v4"),
    ("long_6v4_4m", "table2 --aggregate-only --seeds 3 --algos maddpg_tuned --scenarios 6v4"),
    ("long_6v4_4m", "table3 --aggregate-only --seeds 3 --methods maddpg_tuned_ev_fw --scenarios 6v4"),
    ("long_6v4_4m", "crossplay --seeds 3 --methods maddpg_tuned_ev_fw --scenarios 6v4"),
    (
        "osl_long",
        "osl --aggregate-only --seeds 3 --algos avwppo avwppo_ego surge_cast chemotaxis random sweep "
        f"--conditions {_OBSTACLES}",
    ),
)


def render_json_reports(results: Path) -> dict[str, str]:
    """
    :param results: a results folder
    :return: file name -> Markdown of the reports rendered from a committed JSON record (evasion, clone fit, the
        large odor rooms' calibration)
    """
    from sb3_marl.experiments.osl.calibration_report import render_markdown as render_calibration
    from sb3_marl.experiments.table3.clone_fit import render_markdown as render_clone_fit
    from sb3_marl.experiments.table3.evasion import render_markdown as render_evasion

    out: dict[str, str] = {}
    evasion = results / "evasion.json"
    if evasion.is_file():
        out["evasion.md"] = render_evasion(json.loads(evasion.read_text()))
    clone_fit = results / "clone_fit.json"
    if clone_fit.is_file():
        records = json.loads(clone_fit.read_text())
        episodes = 1000  # the committed record's command (results/README.md)
        out["clone_fit.md"] = render_clone_fit(records, episodes)
    calibration = results / "osl_large_calibration.json"
    if calibration.is_file():
        out["osl_large_calibration.md"] = render_calibration(json.loads(calibration.read_text()))[0]
    return out


def regenerate(results: Path, out: Path, echo: bool = True) -> list[Path]:
    """
    :param results: the committed results folder (read only)
    :param out: where the rebuilt reports go
    :param echo: print each command's status
    :return: the reports written
    """
    written: list[Path] = []
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        copy = Path(tmp) / "results"
        shutil.copytree(results, copy, ignore=shutil.ignore_patterns("*.png"))
        reports = {path.relative_to(copy) for path in copy.rglob("*.md")}
        for path in reports:
            (copy / path).unlink()
        for folder, command in COMMANDS:
            argv = [sys.executable, "-m", "sb3_marl.experiments", *command.split(), "--results", str(copy / folder)]
            proc = subprocess.run(argv, capture_output=True, text=True, env=subprocess_env())
            if echo:
                status = "ok" if proc.returncode == 0 else f"exit {proc.returncode}: {proc.stderr.strip()[-300:]}"
                print(f"{folder or '.'}: {command.split()[0]}: {status}", flush=True)
        for name, text in render_json_reports(copy).items():
            (copy / name).write_text(text)
        for path in sorted(copy.rglob("*.md")):
            rel = path.relative_to(copy)
            if rel.name == "README.md" or rel.parent.name == "crossplay":
                continue
            target = out / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(path, target)
            written.append(target)
    return written


def main(argv: Sequence[str] | None = None) -> int:
    """
    :param argv: ``OUT [--results results]``
    :return: exit status
    """
    parser = argparse.ArgumentParser(prog="python -m sb3_marl.experiments.regenerate_reports", description=__doc__)
    parser.add_argument("out", type=Path, help="folder of the rebuilt reports")
    parser.add_argument("--results", type=Path, default=Path("results"), help="the committed results folder")
    args = parser.parse_args(argv)
    written = regenerate(args.results, args.out)
    print(f"wrote {len(written)} reports into {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
