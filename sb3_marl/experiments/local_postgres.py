"""
A throw-away PostgreSQL server on 127.0.0.1 for distributed runs on one machine and for the tests.

``python sb3_marl/experiments/local_postgres.py start --dir DIR [--port 55432] [--db sb3_marl]`` runs ``initdb`` in
``DIR`` (as user ``postgres`` when run as root: the server refuses to run as root), starts the server listening on
127.0.0.1 only (no other interface; its Unix socket stays inside ``DIR``), creates the database with a random
password, and prints ``export SB3_MARL_TEST_POSTGRES_URL=postgresql://...`` for ``eval``.
``... stop --dir DIR`` stops it (``pg_ctl stop -m fast``). Only the standard library is imported, so the script
runs before the package is installed (``.ci/run`` calls it by path). PostgreSQL itself must be installed
(``apt-get install -y postgresql``, which ``--install`` runs when no ``initdb`` is found).
"""

from __future__ import annotations

import argparse
import glob
import os
import secrets
import shlex
import shutil
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

#: The environment variable the distributed tests read.
URL_VARIABLE = "SB3_MARL_TEST_POSTGRES_URL"
HOST = "127.0.0.1"
USER = "sb3_marl"


def find_bindir() -> Path | None:
    """:return: the folder of ``initdb`` and ``pg_ctl`` (``PATH`` first, then ``/usr/lib/postgresql/<v>/bin``)"""
    on_path = shutil.which("initdb")
    if on_path:
        return Path(os.path.realpath(on_path)).parent
    versions = sorted(glob.glob("/usr/lib/postgresql/*/bin/initdb"), key=lambda p: int(Path(p).parts[-3]))
    return Path(versions[-1]).parent if versions else None


def install() -> None:
    """``apt-get install -y postgresql`` (through ``sudo`` when not root)."""
    prefix = [] if os.geteuid() == 0 else ["sudo", "-n"]
    env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
    subprocess.run([*prefix, "apt-get", "update", "-q"], check=True, env=env)
    subprocess.run([*prefix, "apt-get", "install", "-y", "-q", "postgresql"], check=True, env=env)


def _as_server_user(argv: list[str]) -> list[str]:
    """:return: ``argv`` run as ``postgres`` when this process is root (PostgreSQL refuses root), else as is"""
    if os.geteuid() != 0:
        return argv
    return ["runuser", "-u", "postgres", "--", *argv]


def start(folder: Path, port: int, database: str) -> str:
    """
    :param folder: a new or empty folder for the cluster, its socket, password file and log
    :param port: TCP port on 127.0.0.1
    :param database: database to create
    :return: the connection URL
    :raises RuntimeError: when PostgreSQL is not installed or a step fails (with the step's output)
    """
    bindir = find_bindir()
    if bindir is None:
        raise RuntimeError("PostgreSQL is not installed (no initdb): run with --install, or apt-get install postgresql")
    folder = folder.resolve()
    folder.mkdir(parents=True, exist_ok=True)
    data = folder / "data"
    if data.exists() and any(data.iterdir()):  # a throw-away cluster: its password was never stored, so no reuse
        running = " (still running: run 'stop' first)" if (data / "postmaster.pid").is_file() else ""
        raise RuntimeError(
            f"--dir {folder} already holds a cluster{running}; remove the folder ({shlex.quote(str(folder))}) "
            "or give a new --dir"
        )
    password = secrets.token_hex(16)
    pwfile = folder / "pwfile"
    pwfile.write_text(password + "\n")
    pwfile.chmod(0o600)
    if os.geteuid() == 0:
        shutil.chown(folder, "postgres")
        shutil.chown(pwfile, "postgres")
    steps = [
        [str(bindir / "initdb"), "-D", str(data), "-U", USER, "--auth=scram-sha-256", f"--pwfile={pwfile}", "-E", "UTF8"],
        [
            str(bindir / "pg_ctl"),
            "-D",
            str(data),
            "-l",
            str(folder / "server.log"),
            "-w",
            "-t",
            "60",
            "-o",
            f"-c listen_addresses={HOST} -p {port} -c unix_socket_directories={folder}",
            "start",
        ],
    ]
    for argv in steps:
        proc = subprocess.run(_as_server_user(argv), capture_output=True, text=True)
        if proc.returncode != 0:
            log = folder / "server.log"
            tail = log.read_text()[-2000:] if log.is_file() else ""
            raise RuntimeError(f"{shlex.join(argv)} failed:\n{proc.stdout}{proc.stderr}{tail}")
    pwfile.unlink()
    env = {**os.environ, "PGPASSWORD": password}
    subprocess.run([str(bindir / "createdb"), "-h", HOST, "-p", str(port), "-U", USER, database], check=True, env=env)
    return f"postgresql://{USER}:{password}@{HOST}:{port}/{database}"


def stop(folder: Path) -> None:
    """
    :param folder: the folder given to :func:`start`
    """
    bindir = find_bindir()
    data = folder.resolve() / "data"
    if bindir is None or not (data / "postmaster.pid").is_file():
        return
    subprocess.run(_as_server_user([str(bindir / "pg_ctl"), "-D", str(data), "-w", "-m", "fast", "stop"]), check=False)


def main(argv: Sequence[str] | None = None) -> int:
    """
    :param argv: ``start|stop --dir DIR ...``
    :return: exit status
    """
    parser = argparse.ArgumentParser(prog="local_postgres.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("command", choices=["start", "stop"])
    parser.add_argument("--dir", type=Path, required=True, help="folder of the cluster (created)")
    parser.add_argument("--port", type=int, default=55432, help="TCP port on 127.0.0.1")
    parser.add_argument("--db", default="sb3_marl", help="database name")
    parser.add_argument("--install", action="store_true", help="apt-get install postgresql when it is missing")
    args = parser.parse_args(argv)
    if args.command == "stop":
        stop(args.dir)
        return 0
    try:
        if args.install and find_bindir() is None:
            install()
        url = start(args.dir, args.port, args.db)
    except (RuntimeError, OSError, subprocess.CalledProcessError) as err:
        print(f"local_postgres: {err}", file=sys.stderr)
        return 1
    print(f"export {URL_VARIABLE}={shlex.quote(url)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
