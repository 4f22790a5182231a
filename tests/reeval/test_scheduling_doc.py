"""The recipes of docs/scheduling.md do what they say: the cron line's command, run as cron runs it,
hands the exit code on and prints (so cron mails) only when a person is needed; the systemd units
pass `systemd-analyze verify` and mean what their comments say."""

from __future__ import annotations

import configparser
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from pickeval.errors import EXIT_FAILED, EXIT_LOCKED, EXIT_OK
from pickeval.lake.lock import lake_lock

DOC = Path(__file__).resolve().parents[2] / "docs" / "scheduling.md"
SRV, LAKE, CHECKPOINTS, LOG = (
    "/srv/pickeval",
    "/data/lake",
    "/data/checkpoints",
    "/var/log/pickeval-reeval.log",
)


def _blocks(language: str) -> list[tuple[str, str]]:
    """(the line before, the body) of every fenced block of ``language`` in the doc."""
    text = DOC.read_text()
    return [
        (m.group(1), m.group(2))
        for m in re.finditer(rf"([^\n]*)\n\n?```{language}\n(.*?)```", text, flags=re.DOTALL)
    ]


def _cron_command() -> str:
    ((_, body),) = _blocks("cron")
    (entry,) = [line for line in body.splitlines() if line.strip() and "=" not in line.split()[0]]
    return entry.split(None, 5)[5]  # after the five schedule fields


def _install(tmp_path: Path) -> Path:
    """A stand-in for /srv/pickeval: its .venv/bin/pickeval runs this checkout's pickeval."""
    srv = tmp_path / "srv"
    bin_dir = srv / ".venv" / "bin"
    bin_dir.mkdir(parents=True)
    shim = bin_dir / "pickeval"
    shim.write_text(f'#!/bin/sh\nexec "{sys.executable}" -m pickeval.cli "$@"\n')
    shim.chmod(0o755)
    return srv


def _here(text: str, *, srv: Path, lake: Path, tree: Path, log: Path) -> str:
    for placeholder, real in ((SRV, srv), (LAKE, lake), (CHECKPOINTS, tree), (LOG, log)):
        text = text.replace(placeholder, str(real))
    return text


def test_the_cron_line_hands_on_the_exit_code_and_speaks_only_when_needed(
    lake_copy: Path, shallow_checkpoint: Path, tmp_path: Path
) -> None:
    tree, log = tmp_path / "checkpoints", tmp_path / "reeval.log"
    shutil.copytree(shallow_checkpoint, tree / "good")
    command = _here(_cron_command(), srv=_install(tmp_path), lake=lake_copy, tree=tree, log=log)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}

    def cron() -> subprocess.CompletedProcess[str]:  # cron runs the command with /bin/sh
        return subprocess.run(
            ["/bin/sh", "-c", command], capture_output=True, text=True, env=env, check=False
        )

    done = cron()
    assert (done.returncode, done.stdout, done.stderr) == (EXIT_OK, "", ""), done
    assert "evaluated" in log.read_text()
    broken = shutil.copytree(shallow_checkpoint, tree / "broken")
    (broken / "model.json").write_bytes((broken / "model.json").read_bytes()[:-10])
    failed = cron()
    assert failed.returncode == EXIT_FAILED and failed.stdout == ""
    assert failed.stderr == f"pickeval reeval exited 1; see {log}\n"  # what cron mails
    (shutil.copytree(shallow_checkpoint, tree / "retrained") / "notes.txt").write_text("a new id")
    with lake_lock(lake_copy, "pickeval features"):  # an ingest or `features` writing the lake
        locked = cron()
    assert (locked.returncode, locked.stdout, locked.stderr) == (EXIT_LOCKED, "", ""), locked
    assert "locked by pickeval features" in log.read_text()


def _units(tmp_path: Path) -> dict[str, Path]:
    """The unit files of the doc, written under their names (/srv/pickeval made real)."""
    srv = _install(tmp_path)
    units = {}
    for before, body in _blocks("ini"):
        name = re.search(r"/etc/systemd/system/([\w.-]+)", before)
        assert name is not None, f"an ini block of {DOC.name} without its unit path above it"
        path = tmp_path / "units" / name.group(1)
        path.parent.mkdir(exist_ok=True)
        path.write_text(body.replace(SRV, str(srv)))
        units[name.group(1)] = path
    assert set(units) == {"pickeval-reeval.service", "pickeval-reeval.timer"}
    return units


def _read(path: Path) -> configparser.ConfigParser:
    unit = configparser.ConfigParser(strict=False, interpolation=None)
    unit.optionxform = str  # type: ignore[assignment,method-assign]  # systemd keys are case-sensitive
    unit.read(path)
    return unit


def test_the_units_mean_what_their_comments_say(tmp_path: Path) -> None:
    units = _units(tmp_path)
    timer, service = _read(units["pickeval-reeval.timer"]), _read(units["pickeval-reeval.service"])
    # Persistent= only acts on OnCalendar= timers: without one it does nothing.
    if timer["Timer"].get("Persistent") == "true":
        assert timer["Timer"].get("OnCalendar")
    # 3 (locked) is a skipped pass; 1 (a checkpoint failed) must fail the unit, so it alerts.
    success = set(service["Service"]["SuccessExitStatus"].split())
    assert "3" in success and "1" not in success
    assert service["Service"]["ExecStart"].split()[1:] == _cron_command().split(">>")[0].split()[4:]


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="systemd-analyze is not installed here")
def test_systemd_analyze_verifies_the_units(tmp_path: Path) -> None:
    units = _units(tmp_path)
    verify = subprocess.run(
        ["systemd-analyze", "verify", *map(str, units.values())], capture_output=True, text=True, check=False
    )
    assert verify.returncode == 0, verify.stderr
    assert "Unknown" not in verify.stderr and "ignoring" not in verify.stderr, verify.stderr
    calendar = _read(units["pickeval-reeval.timer"])["Timer"]["OnCalendar"]
    check = subprocess.run(
        ["systemd-analyze", "calendar", calendar], capture_output=True, text=True, check=False
    )
    assert check.returncode == 0, check.stderr
