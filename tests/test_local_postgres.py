"""``local_postgres.py start`` on a folder that already holds a cluster says what to do instead of failing in initdb."""

from __future__ import annotations

from pathlib import Path

import pytest

from sb3_marl.experiments import local_postgres


def test_start_refuses_a_folder_with_a_cluster(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(local_postgres, "find_bindir", lambda: Path("/nonexistent/bin"))
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "PG_VERSION").write_text("15\n")
    with pytest.raises(RuntimeError, match="already holds a cluster; remove the folder"):
        local_postgres.start(tmp_path, 55999, "db")
    (tmp_path / "data" / "postmaster.pid").write_text("1\n")
    assert local_postgres.main(["start", "--dir", str(tmp_path), "--port", "55999"]) == 1
    assert "still running: run 'stop' first" in capsys.readouterr().err
