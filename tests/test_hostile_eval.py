"""Bad input to ``enjoy.py`` and ``python -m sb3_marl.evaluate``: exit 2 with one line naming it, no traceback.

Counts that cannot be right, missing files, files that are not zips or are cut short, zips not saved by the package,
zips of another scenario and unreadable VecNormalize statistics, each through the command a user runs (a child
process, :func:`hostile.run_entry`).
"""

from __future__ import annotations

import json
import shutil
import zipfile
from pathlib import Path

import pytest
from hostile import REPO, assert_refused, run_entry
from test_evaluation_seeds import ENV_ID, tiny_defender_zip

from sb3_marl.common.buffer_io import MAX_VECNORMALIZE_BYTES
from sb3_marl.safe_load import METADATA_MEMBER

ENJOY = [str(REPO / "enjoy.py"), "--env", ENV_ID]
EVALUATE = ["-m", "sb3_marl.evaluate", "--env", ENV_ID]
OTHER_SCENARIO = "DefenseAttack-3v2-v0"  # 20 observations per defender instead of 16


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """
    One tiny zip and the bad files made from it: ``model.zip``, ``notazip.zip`` (text), ``truncated.zip`` (its first
    half), ``plain.zip`` (no metadata member, as plain SB3 saves), and four run folders: ``badjson/``, ``badshape/``
    and ``hugestats/`` (the zip with unreadable or oversized statistics beside it), ``nostats_1/`` (a normalized run
    without its statistics).
    """
    root = tmp_path_factory.mktemp("hostile_eval")
    model = tiny_defender_zip(root / "model.zip")
    (root / "notazip.zip").write_text("this is not a zip file\n")
    data = model.read_bytes()
    (root / "truncated.zip").write_bytes(data[: len(data) // 2])
    with zipfile.ZipFile(model) as source, zipfile.ZipFile(root / "plain.zip", "w") as plain:
        for name in source.namelist():
            if name != METADATA_MEMBER:
                plain.writestr(name, source.read(name))
    for name, stats in (
        ("badjson", '{"format": 2, "obs_rms": '),
        ("badshape", json.dumps({"format": 2, "obs_rms": {"mean": [0.0], "var": [1.0], "count": 1.0, "shape": [1]}})),
    ):
        (root / name).mkdir()
        shutil.copy(model, root / name / "model.zip")
        (root / name / "vecnormalize.json").write_text(stats)
    (root / "hugestats").mkdir()
    shutil.copy(model, root / "hugestats" / "model.zip")
    with (root / "hugestats" / "vecnormalize.json").open("wb") as file:
        file.truncate(MAX_VECNORMALIZE_BYTES + 1)  # sparse
    run = root / "nostats_1"
    (run / "nostats").mkdir(parents=True)
    shutil.copy(model, run / "model.zip")
    (run / "nostats" / "config.yml").write_text("normalize: true\n")
    return root


CASES = [
    ("enjoy -n 0", [*ENJOY, "--model", "model.zip", "-n", "0"], "-n/--n-timesteps"),
    ("enjoy -n -3", [*ENJOY, "--model", "model.zip", "-n", "-3"], "-n/--n-timesteps"),
    ("enjoy missing zip", [*ENJOY, "--model", "missing.zip"], "missing.zip"),
    ("enjoy not a zip", [*ENJOY, "--model", "notazip.zip"], "notazip.zip"),
    ("enjoy truncated zip", [*ENJOY, "--model", "truncated.zip"], "truncated.zip"),
    ("enjoy plain SB3 zip", [*ENJOY, "--model", "plain.zip"], "--unsafe-load"),
    ("enjoy other scenario", [str(REPO / "enjoy.py"), "--env", OTHER_SCENARIO, "--model", "model.zip"], "trained on"),
    ("enjoy --algo of another zip", [*ENJOY, "--model", "model.zip", "--algo", "ppo"], "--algo maddpg"),
    ("enjoy truncated defender", [*ENJOY, "--defender", "truncated.zip"], "truncated.zip"),
    ("enjoy unreadable statistics", [*ENJOY, "--model", "badjson/model.zip"], "vecnormalize.json"),
    ("evaluate -n 0", [*EVALUATE, "--policy", "model.zip", "-n", "0"], "-n/--n-episodes"),
    ("evaluate --n-envs -1", [*EVALUATE, "--policy", "model.zip", "--n-envs", "-1"], "--n-envs"),
    ("evaluate missing zip", [*EVALUATE, "--policy", "missing.zip"], "missing.zip"),
    ("evaluate not a zip", [*EVALUATE, "--policy", "notazip.zip"], "notazip.zip"),
    ("evaluate truncated attacker", [*EVALUATE, "--attacker", "truncated.zip"], "truncated.zip"),
    ("evaluate plain defender", [*EVALUATE, "--defender", "plain.zip"], "plain.zip"),
    ("evaluate plain SB3 zip", [*EVALUATE, "--policy", "plain.zip"], "--unsafe-load"),
    ("evaluate other scenario", ["-m", "sb3_marl.evaluate", "--env", OTHER_SCENARIO, "--policy", "model.zip"], "trained on"),
    ("enjoy oversized statistics", [*ENJOY, "--model", "hugestats/model.zip"], "refusing to read it"),
    ("evaluate oversized statistics", [*EVALUATE, "--policy", "hugestats/model.zip"], "refusing to read it"),
    ("evaluate statistics of another shape", [*EVALUATE, "--policy", "badshape/model.zip"], "shape"),
    ("evaluate normalized run without statistics", [*EVALUATE, "--policy", "nostats_1/model.zip"], "vecnormalize.json"),
]


@pytest.mark.parametrize(("args", "mention"), [case[1:] for case in CASES], ids=[case[0] for case in CASES])
def test_refused_with_one_line(folder: Path, args: list[str], mention: str) -> None:
    assert_refused(run_entry(args, folder), folder, must_mention=mention)
