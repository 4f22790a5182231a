"""Mutation testing of the modules whose product is numbers: ``make mutation``.

Each target (the pure metrics, the split rules, the lake manifest) is mutated by mutmut in a copy of
the checkout of its own, with only its own tests selected, so one target's run never reads another's
results and the checkout itself is never touched. At the end a table says, per module, how many
mutants were made, killed, survived and left unchecked by an interrupted run (other), and the score:
killed / (killed + survived). A mutant that makes its tests
time out or crash is counted killed: the tests did notice it. One that no selected test runs counts as
survived: nothing would have noticed it. ``--survivors`` lists the survivors' names; ``mutmut show
NAME`` in the target's folder prints a mutant's diff.

Usage: python tools/mutation.py [--only metrics|splits|manifest ...] [--jobs N] [--workdir DIR] [--survivors]
                                [--resume | --report-only]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
DEFAULT_WORKDIR = Path(os.environ.get("MUTATION_DIR", "/tmp/pickeval-mutation"))

# mutmut's exit codes per mutant (mutmut.stats.status_by_exit_code): a nonzero test run, a timeout
# (24, 36, 152, 255, -24) or a crash of the worker (-9, -11) all mean the tests noticed the mutant;
# 37 is a type checker's catch, which this tool does not configure.
KILLED_CODES = frozenset({1, 3, 24, 36, 37, 152, 255, -24, -9, -11})
SURVIVED_CODES = frozenset({0, 5, 33})
PYTEST_ARGS: tuple[str, ...] = (
    "-q",
    "-p",
    "no:cacheprovider",
    "-x",
    "-o",
    "tmp_path_retention_count=1000000",
)
PYTEST_ARGS += ("-o", "tmp_path_retention_policy=failed")


@dataclass(frozen=True)
class Target:
    name: str
    mutate: tuple[str, ...]  # globs of files to mutate, relative to the checkout
    tests: tuple[str, ...]  # the tests that own them
    # Tests left out by their full names (pytest -k matches substrings: a part of a name would leave
    # out every test whose name contains it): those on the suite's session lake (tests/conftest.py),
    # which the simulator builds in a minute and which mutmut's forked sessions do not share reliably.
    leave_out: tuple[str, ...] = ()


TARGETS = (
    Target("metrics", ("pickeval/metrics/*",), ("tests/metrics",)),
    Target(
        "splits",
        ("pickeval/splits/*",),
        ("tests/splits",),
        leave_out=(
            "test_a_stored_split_never_straddles_scenes_and_is_stable",
            "test_new_picks_get_a_role_by_the_same_rule_and_old_ones_stay",
            "test_another_rule_under_an_existing_name_is_refused",
            "test_unknown_split_names_the_ones_there_are",
            "test_a_simulated_lake_split_by_tote_never_straddles_a_tote",
        ),
    ),
    Target(
        "manifest",
        ("pickeval/lake/manifest.py",),
        ("tests/lake/test_manifest.py", "tests/lake/test_mutants_manifest.py"),
    ),
)


@dataclass(frozen=True)
class ModuleScore:
    module: str
    mutants: int
    killed: int
    survived: int
    unchecked: int
    survivors: tuple[str, ...]

    @property
    def score(self) -> float:
        """Killed among the mutants checked (an interrupted run leaves some unchecked: "other")."""
        checked = self.killed + self.survived
        return self.killed / checked if checked else math.nan


def _setup_cfg(target: Target) -> str:
    def lines(key: str, values: tuple[str, ...]) -> str:
        return f"{key}=\n" + "".join(f"    {v}\n" for v in values)

    return (
        "[mutmut]\n"
        + lines("source_paths", ("pickeval",))
        + lines("only_mutate", target.mutate)
        + lines("pytest_add_cli_args_test_selection", target.tests)
        # Every mutant runs a new pytest session in a fork of the one that built the session fixtures
        # (tests/conftest.py: the simulated lake, once): keep that session's temporary folders, which
        # pytest would otherwise remove three sessions later, and drop those of passing tests.
        + lines(
            "pytest_add_cli_args",
            PYTEST_ARGS
            + (("-k", " and ".join(f"not {n}" for n in target.leave_out)) if target.leave_out else ()),
        )
        + "use_git_change_detection=false\n"
    )


def prepare(target: Target, workdir: Path) -> Path:
    """A fresh copy of the package, the tests and pyproject.toml (without a [tool.mutmut] table,
    so that mutmut reads the setup.cfg written here); shared/ beside it as beside the checkout."""
    base = workdir / target.name
    if base.exists():
        shutil.rmtree(base)
    repo = base / "repo"
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", ".pytest_cache")
    shutil.copytree(ROOT / "pickeval", repo / "pickeval", ignore=ignore)
    shutil.copytree(ROOT / "tests", repo / "tests", ignore=ignore)
    shutil.copy2(ROOT / "pyproject.toml", repo / "pyproject.toml")
    if "mutmut" in tomllib.loads((repo / "pyproject.toml").read_text()).get("tool", {}):
        raise SystemExit(
            "pyproject.toml has a [tool.mutmut] table: remove it, tools/mutation.py configures mutmut"
        )
    (repo / "setup.cfg").write_text(_setup_cfg(target))
    if SHARED.exists():
        # tests/support/shared.py looks for shared/ beside the tests' root, which is repo/mutants
        (repo / "shared").symlink_to(SHARED, target_is_directory=True)
    return repo


def run_mutmut(repo: Path, *, jobs: int, names: tuple[str, ...] = ()) -> int:
    mutmut = Path(sys.executable).with_name("mutmut")
    if not mutmut.exists():
        raise SystemExit(f"{mutmut} not found: install the extra with pip install -e '.[mutation]'")
    # The folder must exist before Python starts: a missing PYTHONPATH entry is cached as having no
    # finder, and the installed (unmutated) package would be imported instead.
    (repo / "mutants").mkdir(exist_ok=True)
    env = dict(os.environ, PYTHONPATH=str(repo / "mutants"), CI="")
    cmd = ["nice", "-n", "19", str(mutmut), "run", "--max-children", str(jobs), *names]
    return subprocess.run(cmd, cwd=repo, env=env, check=False).returncode


def collect(repo: Path) -> list[ModuleScore]:
    """Per mutated file, the verdicts mutmut stored in its ``.meta`` file."""
    scores = []
    for meta in sorted((repo / "mutants").rglob("*.py.meta")):
        verdicts: dict[str, int | None] = json.loads(meta.read_text())["exit_code_by_key"]
        if not verdicts:
            continue
        module = str(meta.relative_to(repo / "mutants")).removesuffix(".meta")
        killed = sum(1 for c in verdicts.values() if c in KILLED_CODES)
        survivors = tuple(sorted(k for k, c in verdicts.items() if c in SURVIVED_CODES))
        unchecked = len(verdicts) - killed - len(survivors)
        scores.append(ModuleScore(module, len(verdicts), killed, len(survivors), unchecked, survivors))
    return scores


def _percent(score: float) -> str:
    return f"{score:>6.1%}" if math.isfinite(score) else f"{'-':>6}"


def table(scores: list[ModuleScore]) -> str:
    width = max([len("module"), *(len(s.module) for s in scores)])
    head = f"{'module':<{width}}  {'mutants':>7}  {'killed':>6}  {'survived':>8}  {'other':>5}  {'score':>6}"
    rows = [head, "-" * len(head)]
    for s in scores:
        rows.append(
            f"{s.module:<{width}}  {s.mutants:>7}  {s.killed:>6}  {s.survived:>8}  {s.unchecked:>5}  "
            f"{_percent(s.score)}"
        )
    total = ModuleScore(
        "total",
        sum(s.mutants for s in scores),
        sum(s.killed for s in scores),
        sum(s.survived for s in scores),
        sum(s.unchecked for s in scores),
        (),
    )
    rows += [
        "-" * len(head),
        f"{'total':<{width}}  {total.mutants:>7}  {total.killed:>6}  "
        f"{total.survived:>8}  {total.unchecked:>5}  {_percent(total.score)}",
    ]
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", action="append", choices=[t.name for t in TARGETS])
    parser.add_argument("--jobs", type=int, default=int(os.environ.get("MUTATION_JOBS", "2")))
    parser.add_argument("--workdir", type=Path, default=DEFAULT_WORKDIR)
    parser.add_argument("--survivors", action="store_true", help="list every surviving mutant")
    parser.add_argument("--report-only", action="store_true", help="read the last run's results, run nothing")
    parser.add_argument(
        "--resume", action="store_true", help="go on with the mutants the last run left unchecked"
    )
    parser.add_argument(
        "--mutants",
        action="append",
        default=[],
        metavar="GLOB",
        help="check only these mutants (mutmut names, e.g. 'pickeval.metrics.resample.*'); implies --resume",
    )
    args = parser.parse_args(argv)
    chosen = [t for t in TARGETS if not args.only or t.name in args.only]
    scores: list[ModuleScore] = []
    for target in chosen:
        repo = args.workdir / target.name / "repo"
        if not args.report_only:
            print(f"mutation: {target.name} ({', '.join(target.mutate)}) with {', '.join(target.tests)}")
            if not ((args.resume or args.mutants) and repo.is_dir()):
                repo = prepare(target, args.workdir)
            code = run_mutmut(repo, jobs=args.jobs, names=tuple(args.mutants))
            if code != 0:
                print(f"mutation: mutmut exited {code} for {target.name} (see {repo})", file=sys.stderr)
                return 1
        scores += collect(repo)
    print(table(scores))
    if args.survivors:
        for s in scores:
            for name in s.survivors:
                print(f"survived: {name}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
