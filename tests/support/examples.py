"""The examples of the README and the docs pages, read and run as a user would run them.

A page marks each example with an HTML comment on the line before its fenced block (a reader of the
rendered page does not see it):

- ``<!-- example: run -->``: every line of the ``sh`` block runs in a shell, in order, in the page's
  folder, and must exit 0; ``<!-- example: run, exit N -->``: each line must exit N;
- ``<!-- example: file NAME -->``: the block is written to the file NAME in that folder;
- ``<!-- example: python -->``: the block runs as a Python script in that folder;
- ``<!-- example: not run: REASON -->``: shown only; the reason says why, and what runs instead.

A shell block holding a ``pickeval`` command without a mark is an error of the page (`unmarked`).
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PAGES = tuple(
    ["README.md"]
    + [f"docs/{name}.md" for name in ("models", "deep-model", "testbed", "lake", "reliability")]
    + [f"docs/{name}.md" for name in ("configuration", "benchmarks", "off-policy")]
)
"""The pages whose examples these tests run (docs/analysts.md and docs/scheduling.md have their own)."""

_MARK = re.compile(r"^<!-- example: (.+?) -->$")
_EXIT = re.compile(r"^run, exit (\d+)$")


@dataclass(frozen=True)
class Example:
    """One fenced block of a page, with the mark on the line before it (empty when unmarked)."""

    page: str
    line: int  # of the opening fence, 1-based
    lang: str
    text: str
    mark: str

    @property
    def role(self) -> str:
        """run, file, python, not run, or "" when unmarked (or marked with something unknown)."""
        if self.mark == "run" or _EXIT.match(self.mark):
            return "run"
        if self.mark == "python":
            return "python"
        if self.mark.startswith("file ") and self.file_name:
            return "file"
        if self.mark.startswith("not run:") and self.reason:
            return "not run"
        return ""

    @property
    def exit_code(self) -> int:
        match = _EXIT.match(self.mark)
        return int(match.group(1)) if match else 0

    @property
    def file_name(self) -> str:
        return self.mark.removeprefix("file ").strip()

    @property
    def reason(self) -> str:
        return self.mark.removeprefix("not run:").strip()

    def commands(self) -> list[str]:
        """The block's command lines (comment lines and blank ones left out)."""
        return [line for line in self.text.splitlines() if line.strip() and not line.lstrip().startswith("#")]

    def where(self) -> str:
        return f"{self.page}:{self.line}"


def examples(page: str) -> list[Example]:
    """Every fenced block of ``page`` (a path relative to the checkout's root), in order."""
    lines = (ROOT / page).read_text().splitlines()
    found: list[Example] = []
    k = 0
    while k < len(lines):
        if not lines[k].startswith("```"):
            k += 1
            continue
        start, lang = k, lines[k].removeprefix("```").strip()
        end = next(j for j in range(k + 1, len(lines)) if lines[j].startswith("```"))
        before = next((lines[j] for j in range(start - 1, -1, -1) if lines[j].strip()), "")
        match = _MARK.match(before.strip())
        text = "\n".join(lines[start + 1 : end]) + "\n"
        found.append(Example(page, start + 1, lang, text, match.group(1) if match else ""))
        k = end + 1
    return found


def unmarked(example: Example) -> bool:
    """A shell block that shows pickeval commands but says neither that it runs nor why it does not."""
    shows_commands = example.lang == "sh" and any(c.startswith("pickeval ") for c in example.commands())
    return shows_commands and example.role == ""


def shell_env() -> dict[str, str]:
    """The user's environment with this checkout's ``pickeval`` first: its virtual environment's
    scripts on PATH and the checkout's package first on the import path."""
    env = dict(os.environ)
    env["PATH"] = os.pathsep.join((str(Path(sys.executable).parent), env.get("PATH", "")))
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH", "")) if p)
    env["COLUMNS"] = "120"
    return env


@dataclass(frozen=True)
class Ran:
    """One command of an example, as it ran."""

    example: Example
    command: str
    returncode: int
    stdout: str
    stderr: str

    def describe(self) -> str:
        tail = (self.stdout[-1500:] + "\n" + self.stderr[-1500:]).strip()
        return f"{self.example.where()}: `{self.command}` exited {self.returncode}:\n{tail}"


def run_examples(
    found: list[Example],
    folder: Path,
    *,
    roles: tuple[str, ...] = ("run", "file", "python"),
    skip: tuple[str, ...] = (),
    timeout_s: float = 600,
) -> list[Ran]:
    """Write the file examples and run the run and python examples of ``found`` in ``folder`` (those
    of ``roles``), in page order, stopping at the first command whose exit code is not the one its
    mark says. Commands containing any of ``skip`` are passed over."""
    ran: list[Ran] = []
    env = shell_env()
    for example in (e for e in found if e.role in roles):
        if example.role == "file":
            (folder / example.file_name).write_text(example.text)
            continue
        if example.role == "python":
            script = folder / f"example-{example.line}.py"
            script.write_text(example.text)
            commands = [f"{sys.executable} {script.name}"]
        elif example.role == "run":
            commands = [c for c in example.commands() if not any(s in c for s in skip)]
        else:
            continue
        for command in commands:
            done = subprocess.run(
                ["bash", "-c", command],
                cwd=folder,
                env=env,
                capture_output=True,
                text=True,
                timeout=timeout_s,
                check=False,
            )
            result = Ran(example, command, done.returncode, done.stdout, done.stderr)
            ran.append(result)
            if done.returncode != example.exit_code:
                raise AssertionError(f"expected exit {example.exit_code}; " + result.describe())
    return ran
