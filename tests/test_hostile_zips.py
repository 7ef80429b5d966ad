"""
Hostile saved zips through every entry point that loads one: ``python -m sb3_marl.export``, the Python API
(``sb3_marl.load``), ``python -m sb3_marl.evaluate --policy`` / ``--defender``, ``enjoy.py -f`` / ``--defender``.

Each zip is built from one small real zip saved by the package: payloads in described keys, an extra ``:serialized:``
key, ``env`` naming a module next to the zip (SB3 would ``gymnasium.make`` it, which imports it), a module-named
``policy_class``, a 1023 MiB member of zeros (a 1 MB file), ``net_arch: [40000, 40000]``, a member named out of the
zip, VecEnv options that would choose files (``monitor_dir``), processes (``num_cpus``) or the backend (``native``),
a truncated zip, a file that is not a zip, a missing file. Every case must be refused as data
(:func:`hostile.assert_refused`: exit 2, one line, no traceback, no marker, peak RSS < 1 GiB), and nothing may be
written outside the case's folder. The API cases run a three-line script that prints the exception's class and
message and exits 2.
"""

from __future__ import annotations

import json
import shutil
import struct
import sys
import time
import zipfile
import zlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from hostile import REPO, assert_refused, files_under, marker_path, run_entry
from stable_baselines3 import PPO
from test_safe_load import rewrite, serialized

import sb3_marl
from sb3_marl import make_vec_env
from sb3_marl.safe_load import METADATA_MEMBER
from sb3_marl.saving import save_model

SPREAD = "mpe2/simple_spread_v3"
DEFENSE = "DefenseAttack-2v2-v0"
ENJOY = str(REPO / "enjoy.py")
#: The Python API, as a user's script calls it: the loader's exceptions are the clear errors.
API = (
    "import sys\nimport sb3_marl\n"
    "try:\n    sb3_marl.load(sys.argv[1])\n"
    "except (ValueError, FileNotFoundError) as err:\n    print(f'{type(err).__name__}: {err}', file=sys.stderr)\n"
    "    sys.exit(2)\n"
)
MODULE = "helpers"
HUGE_MIB = 1023
#: The zip format's local header, central directory entry and end record (APPNOTE 4.3.7, 4.3.12, 4.3.16).
LOCAL, CENTRAL, END = ("<4s2B4HL2L2H", b"PK\x03\x04"), ("<4s4B4HL2L5H2L", b"PK\x01\x02"), ("<4s4H2LH", b"PK\x05\x06")


def write_module(folder: Path) -> None:
    """``helpers.py`` next to the zip (the working folder is on ``sys.path``): importing it creates the marker."""
    (folder / f"{MODULE}.py").write_text(f"import pathlib\npathlib.Path({str(marker_path(folder))!r}).touch()\nEvil = None\n")


def _stored_entry(name: str, payload: bytes, crc: int, size: int, method: int, offset: int) -> tuple[bytes, bytes]:
    """Local header (with the data) and central directory entry of one member."""
    encoded = name.encode()
    local = struct.pack(*LOCAL, 20, 0, 0, method, 0, 33, crc, len(payload), size, len(encoded), 0)
    fields = (20, 3, 20, 0, 0, method, 0, 33, crc, len(payload), size, len(encoded), 0, 0, 0, 0, 0o600 << 16, offset)
    central = struct.pack(*CENTRAL, *fields)
    return local + encoded + payload, central + encoded


def zip_with_zeros(src: Path, dst: Path, name: str, n_mib: int) -> Path:
    """
    Copy a zip with member ``name`` replaced by ``n_mib`` MiB of zeros, deflated to about 1 KB per MiB. The deflate
    stream is one fully flushed block repeated (each block stands alone), so building it takes a CRC pass, not the
    seconds of compressing a gigabyte.
    """
    chunk = b"\0" * 2**20
    compressor = zlib.compressobj(9, zlib.DEFLATED, -15)
    block = compressor.compress(chunk) + compressor.flush(zlib.Z_FULL_FLUSH)
    crc = 0
    for _ in range(n_mib):
        crc = zlib.crc32(chunk, crc)
    bomb = block * n_mib + compressor.flush()
    with zipfile.ZipFile(src) as archive:
        members = [(n, archive.read(n)) for n in archive.namelist() if n != name]
    local_parts, central_parts, offset = [], [], 0
    for member, content in [*members, (name, None)]:
        entry = (
            _stored_entry(member, content, zlib.crc32(content), len(content), zipfile.ZIP_STORED, offset)
            if content is not None
            else _stored_entry(member, bomb, crc, n_mib * 2**20, zipfile.ZIP_DEFLATED, offset)
        )
        local_parts.append(entry[0])
        central_parts.append(entry[1])
        offset += len(entry[0])
    dst.write_bytes(assemble(local_parts, central_parts, offset))
    return dst


def assemble(local_parts: list[bytes], central_parts: list[bytes], offset: int, count: int | None = None) -> bytes:
    """:return: the zip of these members, its end record declaring ``count`` members (default: the true count)"""
    central = b"".join(central_parts)
    count = len(central_parts) if count is None else count
    return b"".join(local_parts) + central + struct.pack(*END, 0, 0, count, count, len(central), offset, 0)


def zip_with_members(src: Path, dst: Path, n_extra: int, declared: int | None = None) -> Path:
    """Copy a zip (stored) with ``n_extra`` empty members added, its end record declaring ``declared`` members."""
    with zipfile.ZipFile(src) as archive:
        members = [(n, archive.read(n)) for n in archive.namelist()]
    members += [(f"extra/{i:06d}", b"") for i in range(n_extra)]
    local_parts, central_parts, offset = [], [], 0
    for member, content in members:
        local, central = _stored_entry(member, content, zlib.crc32(content), len(content), zipfile.ZIP_STORED, offset)
        local_parts.append(local)
        central_parts.append(central)
        offset += len(local)
    dst.write_bytes(assemble(local_parts, central_parts, offset, declared))
    return dst


@pytest.fixture(scope="module")
def spread_zip(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny PPO zip of simple_spread (two agents), saved by the package."""
    env = make_vec_env(SPREAD, n_envs=1, seed=0, env_kwargs={"N": 2, "max_cycles": 10})
    model = PPO("MlpPolicy", env, n_steps=32, batch_size=32, n_epochs=1, seed=0, device="cpu", policy_kwargs={"net_arch": [8]})
    model.learn(32)
    path = save_model(model, tmp_path_factory.mktemp("spread") / "ppo")
    env.close()
    return path


@pytest.fixture(scope="module")
def defender_zip(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An untrained PPO zip of the defense game's defenders (rule attackers)."""
    env = make_vec_env(DEFENSE, n_envs=1, seed=0)
    model = PPO("MlpPolicy", env, n_steps=8, batch_size=8, n_epochs=1, seed=0, device="cpu", policy_kwargs={"net_arch": [8]})
    path = save_model(model, tmp_path_factory.mktemp("defender") / "ppo", env=env)
    env.close()
    return path


# --------------------------------------------------------------------------------------------- hostile zips
def env_module(src: Path, folder: Path) -> Path:
    write_module(folder)
    return rewrite(src, folder / "model.zip", data=lambda data: data.update(env=f"{MODULE}:Evil"))


def extra_serialized(src: Path, folder: Path) -> Path:
    return rewrite(
        src, folder / "model.zip", data=lambda data: data.update(innocent_looking_key=serialized(marker_path(folder)))
    )


def policy_class_module(src: Path, folder: Path) -> Path:
    write_module(folder)
    return rewrite(src, folder / "model.zip", data=lambda data: data.update(policy_class=f"{MODULE}:Evil"))


def huge_net_arch(src: Path, folder: Path) -> Path:
    return rewrite(src, folder / "model.zip", data=lambda data: data.update(policy_kwargs={"net_arch": [40000, 40000]}))


def huge_net_arch_in_metadata(src: Path, folder: Path) -> Path:
    """``policy_kwargs`` pickled (a payload) in ``data``, described with the huge ``net_arch`` in the metadata."""
    described = {"$type": "dict", "items": {"net_arch": [40000, 40000]}}
    return rewrite(
        src,
        folder / "model.zip",
        data=lambda data: data.update(policy_kwargs=serialized(marker_path(folder))),
        metadata=lambda meta: meta["objects"].update(policy_kwargs=described),
    )


def traversal(src: Path, folder: Path) -> Path:
    return rewrite(src, folder / "model.zip", members={"../escaped.pth": b"PK\x03\x04", "../../escaped.txt": b"x"})


def vec_env_option(key: str, value: Callable[[Path], Any]) -> Callable[[Path, Path], Path]:
    def build(src: Path, folder: Path) -> Path:
        option = value(folder)
        return rewrite(src, folder / "model.zip", metadata=lambda meta: meta["vec_env_kwargs"].update({key: option}))

    return build


def elsewhere(folder: Path) -> str:
    """A folder beside the case's folder: a monitor file there would be a file written outside it."""
    other = folder.parent / f"{folder.name}_elsewhere"
    other.mkdir(exist_ok=True)
    return str(other)


def truncated(src: Path, folder: Path) -> Path:
    raw = src.read_bytes()
    (folder / "model.zip").write_bytes(raw[: len(raw) * 2 // 3])
    return folder / "model.zip"


def not_a_zip(src: Path, folder: Path) -> Path:
    (folder / "model.zip").write_text("<html>404 Not Found</html>\n")
    return folder / "model.zip"


def missing(src: Path, folder: Path) -> Path:
    return folder / "model.zip"


def huge_member(src: Path, folder: Path) -> Path:
    return zip_with_zeros(src, folder / "model.zip", "policy.pth", HUGE_MIB)


def many_members(src: Path, folder: Path) -> Path:
    """60000 members (a 5 MB file): refused from the end record, before ``zipfile`` builds an entry for each."""
    return zip_with_members(src, folder / "model.zip", 60_000)


def many_members_understated(src: Path, folder: Path) -> Path:
    """1500 members in a small central directory whose end record declares 10: refused by the members read."""
    return zip_with_members(src, folder / "model.zip", 1500, declared=10)


#: case -> (builder, text the error line names)
CASES: dict[str, tuple[Callable[[Path, Path], Path], str]] = {
    "env_module": (env_module, "'env'"),
    "extra_serialized_key": (extra_serialized, "innocent_looking_key"),
    "policy_class_module": (policy_class_module, "policy_class"),
    "huge_member": (huge_member, "budget"),
    "many_members": (many_members, "more than the 1000 members"),
    "many_members_understated": (many_members_understated, "members, more than the 1000 a saved model"),
    "huge_net_arch": (huge_net_arch, "40000"),
    "huge_net_arch_in_metadata": (huge_net_arch_in_metadata, "40000"),
    "traversal_member": (traversal, "path out of the zip"),
    "monitor_dir": (vec_env_option("monitor_dir", elsewhere), "monitor_dir"),
    "num_cpus": (vec_env_option("num_cpus", lambda folder: 64), "num_cpus"),
    "native": (vec_env_option("native", lambda folder: True), "native"),
    "truncated": (truncated, "not a valid zip file (truncated or corrupted download?)"),
    "not_a_zip": (not_a_zip, "is not a zip file"),
    "missing": (missing, "no saved model"),
}


def check_refused(outcome: Any, folder: Path, mention: str, before: set[Path]) -> str:
    """:func:`hostile.assert_refused`, and: no ``--unsafe-load`` advice for a broken file, no file written anywhere."""
    line = assert_refused(outcome, folder, must_mention=mention)
    if "zip file" in mention:
        assert "unsafe" not in line, line
    assert files_under(folder) == before, sorted(files_under(folder) - before)
    for other in (folder.parent / f"{folder.name}_elsewhere", folder.parent / "escaped.pth", folder.parent / "escaped.txt"):
        assert not other.exists() or (other.is_dir() and not any(other.iterdir())), f"{other} was written"
    return line


def build(case: str, src: Path, folder: Path) -> tuple[Path, set[Path]]:
    path = CASES[case][0](src, folder)
    return path, files_under(folder)


# ------------------------------------------------------------------------------------------------- the API
@pytest.mark.parametrize("case", sorted(CASES))
def test_api(spread_zip: Path, tmp_path: Path, case: str) -> None:
    path, before = build(case, spread_zip, tmp_path)
    line = check_refused(run_entry(["-c", API, str(path)], tmp_path), tmp_path, CASES[case][1], before)
    broken = {"missing": "FileNotFoundError", "truncated": "BrokenModelFileError", "not_a_zip": "BrokenModelFileError"}
    assert line.startswith(f"{broken.get(case, 'UnsafeModelFileError')}: "), line


# ---------------------------------------------------------------------------------------------- the export
EXPORT_CASES = [
    *("env_module", "extra_serialized_key", "huge_member", "many_members", "huge_net_arch", "native", "truncated"),
    "not_a_zip",
]


@pytest.mark.parametrize("case", EXPORT_CASES)
def test_export(spread_zip: Path, tmp_path: Path, case: str) -> None:
    path, before = build(case, spread_zip, tmp_path)
    start = time.monotonic()
    outcome = run_entry(["-m", "sb3_marl.export", str(path), "--onnx", str(tmp_path / "out" / "actor.onnx")], tmp_path)
    check_refused(outcome, tmp_path, CASES[case][1], before)
    assert time.monotonic() - start < 120, "refused too slowly: something was built first"


def test_export_missing_zip_and_folder_output(spread_zip: Path, tmp_path: Path) -> None:
    outcome = run_entry(["-m", "sb3_marl.export", str(tmp_path / "nope.zip"), "--onnx", "actor.onnx"], tmp_path)
    check_refused(outcome, tmp_path, "no saved model", set())
    (tmp_path / "out").mkdir()
    outcome = run_entry(["-m", "sb3_marl.export", str(spread_zip), "--onnx", str(tmp_path / "out")], tmp_path)
    check_refused(outcome, tmp_path, "is a folder", set())


def test_export_of_payloads_in_described_keys_runs_none(spread_zip: Path, tmp_path: Path) -> None:
    """Payloads where SB3 pickles (``lr_schedule``, ``policy_class``, ``_last_obs``) are rebuilt from the metadata."""
    marker = marker_path(tmp_path)

    def poison(data: dict[str, Any]) -> None:
        for key in ("lr_schedule", "policy_class", "_last_obs", "clip_range"):
            data[key] = serialized(marker)

    path = rewrite(spread_zip, tmp_path / "model.zip", data=poison)
    outcome = run_entry(["-m", "sb3_marl.export", str(path), "--onnx", str(tmp_path / "actor.onnx")], tmp_path)
    assert outcome.returncode == 0 and (tmp_path / "actor.onnx").is_file(), outcome.describe()
    assert not marker.exists()


# -------------------------------------------------------------------------------------- evaluate and enjoy
def run_folder(path: Path, folder: Path) -> Path:
    """Put a zip where ``-f logs --algo ppo --env SPREAD`` looks for the latest run."""
    run = folder / "logs" / "ppo" / "mpe2-simple_spread_v3_1"
    run.mkdir(parents=True)
    if path.exists():
        shutil.move(path, run / "mpe2-simple_spread_v3.zip")
    return folder / "logs"


@pytest.mark.parametrize("case", ["env_module", "monitor_dir", "truncated", "many_members"])
def test_evaluate_policy(spread_zip: Path, tmp_path: Path, case: str) -> None:
    path, before = build(case, spread_zip, tmp_path)
    outcome = run_entry(["-m", "sb3_marl.evaluate", "--env", SPREAD, "--policy", str(path), "-n", "2"], tmp_path)
    check_refused(outcome, tmp_path, CASES[case][1], before)


@pytest.mark.parametrize("case", ["env_module", "monitor_dir"])
def test_enjoy_folder(spread_zip: Path, tmp_path: Path, case: str) -> None:
    path, _ = build(case, spread_zip, tmp_path)
    logs = run_folder(path, tmp_path)
    before = files_under(tmp_path)
    outcome = run_entry([ENJOY, "--algo", "ppo", "--env", SPREAD, "-f", str(logs), "-n", "1"], tmp_path)
    check_refused(outcome, tmp_path, CASES[case][1], before)


@pytest.mark.parametrize(
    "entry",
    [["-m", "sb3_marl.evaluate", "--env", DEFENSE, "-n", "2"], [ENJOY, "--env", DEFENSE, "-n", "1"]],
    ids=["evaluate", "enjoy"],
)
def test_defender_zip(defender_zip: Path, tmp_path: Path, entry: list[str]) -> None:
    path, before = build("env_module", defender_zip, tmp_path)
    check_refused(run_entry([*entry, "--defender", str(path)], tmp_path), tmp_path, "'env'", before)


# ------------------------------------------------------------------------------------ the cases are live
def test_the_env_case_runs_its_module_under_sb3s_own_loader(
    spread_zip: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """What the env case proves: with SB3's pickle-based loader the module named in ``data["env"]`` is imported."""
    path = env_module(spread_zip, tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    sys.modules.pop(MODULE, None)
    try:
        with pytest.raises(Exception):  # noqa: B017  (whatever SB3 does after the import)
            sb3_marl.load(path, unsafe=True)
    finally:
        sys.modules.pop(MODULE, None)  # the other cases check that nothing imported it
    assert marker_path(tmp_path).exists()


def test_the_huge_member_is_small_on_disk_and_whole(spread_zip: Path, tmp_path: Path) -> None:
    path = huge_member(spread_zip, tmp_path)
    assert path.stat().st_size < 2 * 2**20
    with zipfile.ZipFile(path) as archive:
        assert archive.getinfo("policy.pth").file_size == HUGE_MIB * 2**20
        with archive.open("policy.pth") as member:
            assert member.read(2**20) == b"\0" * 2**20
        assert json.loads(archive.read(METADATA_MEMBER))["algo"] == "ppo"


# ------------------------------------------------------------------------------------------ team warm start
@pytest.fixture(scope="module")
def maddpg_zip(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny Table 2-like defenders' MADDPG zip, the kind ``teams.defender.init_actor_from`` names."""
    from test_team_warm_start import train_source

    return train_source(tmp_path_factory.mktemp("maddpg") / DEFENSE)


WARM_START_CASES = ["env_module", "huge_net_arch", "huge_member", "traversal_member", "monitor_dir", "truncated", "not_a_zip"]


@pytest.mark.parametrize("case", WARM_START_CASES)
def test_team_warm_start(maddpg_zip: Path, tmp_path: Path, case: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """``init_actor_from`` (in process: a team run builds its models, then warm-starts them) refuses the same zips."""
    from test_team_warm_start import trainer

    from sb3_marl.teams.warm_start import WarmStartError

    path, before = build(case, maddpg_zip, tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))  # as for a run started next to helpers.py
    sys.modules.pop(MODULE, None)
    with pytest.raises(WarmStartError) as err:
        trainer(path)
    message = str(err.value)
    assert message.startswith("teams.defender.init_actor_from: ") and CASES[case][1].lower() in message.lower(), message
    assert "\n" not in message and not marker_path(tmp_path).exists() and MODULE not in sys.modules
    assert files_under(tmp_path) == before


def test_team_warm_start_config_alias_bomb(maddpg_zip: Path, tmp_path: Path) -> None:
    """The run's ``config.yml`` beside the zip (read to see whether it normalized) is read with the bounded reader."""
    from test_hostile_configs import BOMB
    from test_team_warm_start import trainer

    from sb3_marl.teams.warm_start import WarmStartError

    path = tmp_path / f"{DEFENSE}.zip"
    shutil.copy(maddpg_zip, path)
    (tmp_path / DEFENSE).mkdir()
    (tmp_path / DEFENSE / "config.yml").write_text(BOMB)
    with pytest.raises(WarmStartError, match=r"init_actor_from: .*config\.yml.*alias"):
        trainer(path)
