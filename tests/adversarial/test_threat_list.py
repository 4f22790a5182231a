"""The threat list (README.md of this folder) names every adversarial module, and nothing else."""

from __future__ import annotations

import re
from pathlib import Path

HERE = Path(__file__).parent


def test_every_adversarial_module_is_listed_and_every_listed_one_exists() -> None:
    listed = {
        name
        for line in (HERE / "README.md").read_text().splitlines()
        if line.startswith("- ")
        for name in re.findall(r"(?:^- |, )(test_[a-z0-9_]+\*?)", line)
    }
    modules = {p.stem for p in HERE.glob("test_*.py")} - {"test_threat_list"}
    patterns = {name for name in listed if name.endswith("*")}
    covered = {m for m in modules if any(m.startswith(p[:-1]) for p in patterns)}
    assert sorted(modules - listed - covered) == []
    assert sorted(name for name in listed - modules - patterns) == []
