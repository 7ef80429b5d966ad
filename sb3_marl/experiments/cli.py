"""
``python -m sb3_marl.experiments table2 --seeds K --jobs J [--algos ...] [--scenarios ...] [--timesteps N]
[--results results] [--eval-episodes 1000]``: run the Table 2 grid (finished runs are skipped) and aggregate it.

Every subcommand is a :class:`~sb3_marl.experiments.core.study.Study` of one study package (``table2``, ``table3``,
``osl``, ``warehouse``); :data:`STUDIES` lists them in the order of ``--help``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from sb3_marl.experiments.core.study import Study
from sb3_marl.experiments.osl.calibration_study import OslCalibrationStudy
from sb3_marl.experiments.osl.study import OslStudy
from sb3_marl.experiments.table2.study import Table2SeedsStudy, Table2Study
from sb3_marl.experiments.table3.clone_fit import CloneFitStudy
from sb3_marl.experiments.table3.evasion import EvasionStudy
from sb3_marl.experiments.table3.reevaluate import ReevaluateStudy
from sb3_marl.experiments.table3.study import CrossplayStudy, Table3Study
from sb3_marl.experiments.warehouse.study import WarehouseStudy

#: The subcommands of ``python -m sb3_marl.experiments``.
STUDIES: tuple[Study, ...] = (
    Table2Study(),
    Table2SeedsStudy(),
    Table3Study(),
    CrossplayStudy(),
    WarehouseStudy(),
    OslStudy(),
    ReevaluateStudy(),
    EvasionStudy(),
    CloneFitStudy(),
    OslCalibrationStudy(),
)


def build_parser() -> argparse.ArgumentParser:
    """:return: the parser of ``python -m sb3_marl.experiments``"""
    parser = argparse.ArgumentParser(prog="python -m sb3_marl.experiments", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for study in STUDIES:
        study.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """
    :param argv: arguments (default: ``sys.argv[1:]``)
    :return: exit status
    """
    args = build_parser().parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)
    study = next(study for study in STUDIES if study.name == args.command)
    return study.run(args)
