"""Nothing outside `pickeval.lake` writes into a lake's table folders except through its transaction
API: the low-level writers (atomic file writes, durable renames, folder creation, the Delta logs,
manifest saves) are used inside the lake package only. Writers elsewhere write new files with
`write_new_file` (or stage them with `PartWriter`) and commit them with `Lake.transaction`."""

from __future__ import annotations

import re
from pathlib import Path

import pickeval

PACKAGE = Path(pickeval.__file__).parent
LOW_LEVEL = re.compile(
    r"\b(write_atomic|commit_rename|make_folder|fsync_file|fsync_folder|create_write_transaction"
    r"|create_table_with_add_actions)\b|pickeval\.lake\.(delta|durable)\b|^\s*(from|import) deltalake\b"
    r"|\bManifest\b.*\.save\(|\bmanifest\.save\(",
    re.MULTILINE,
)


def _outside_the_lake() -> list[Path]:
    return sorted(p for p in PACKAGE.rglob("*.py") if (PACKAGE / "lake") not in p.parents)


def test_no_module_outside_the_lake_uses_its_low_level_writers() -> None:
    found = [
        f"{path.relative_to(PACKAGE.parent)}:{text[: m.start()].count(chr(10)) + 1}: {m.group(0).strip()}"
        for path in _outside_the_lake()
        for text in [path.read_text()]
        for m in LOW_LEVEL.finditer(text)
    ]
    assert found == []


def test_the_rule_catches_a_direct_write() -> None:
    """The pattern is not vacuous: the lines it exists to refuse match it."""
    for line in (
        "from pickeval.lake.parquet import write_atomic",
        "    commit_rename(tmp, target)",
        "from pickeval.lake.delta import commit",
        "import deltalake",
        "    manifest.save(lake)",
    ):
        assert LOW_LEVEL.search(line), line
    assert _outside_the_lake() and all(
        "lake" not in p.relative_to(PACKAGE).parts[:1] for p in _outside_the_lake()
    )
