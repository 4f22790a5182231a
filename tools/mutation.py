"""Mutation testing of the modules whose product is numbers: ``make mutation``.

Each module of a target (the pure metrics, the split rules, the lake manifest, the commit code) is
mutated by mutmut in a copy of the checkout of its own, ``WORKDIR/<target>/<module>/repo``, with
only the tests that cover it selected (the target's tests, or a narrower set for the modules whose
every mutant would otherwise run minutes of tests), so one module's run never reads another's
results, a run can stop after any module, and the checkout itself is never touched.

At the end a table says, per module, how many mutants were made, killed, survived (split into the
survivors classified equivalent or harmless in ``tools/mutation_survivors.toml`` and the rest, which
are gaps until a test kills them or a reason classifies them) and left unchecked by an interrupted
run (other), and the score: killed / (killed + survived). A mutant that makes its tests time out or
crash is counted killed: the tests did notice it. One that no selected test runs counts as
survived: nothing would have noticed it. ``--survivors`` lists the unclassified survivors' names
(``--all-survivors`` the classified ones too); ``mutmut show NAME`` in the module's folder prints a
mutant's diff.

``--recheck`` runs only the last run's unclassified survivors again, against the checkout's current
tests and package: a new killing test is checked in minutes, not the hours of a full run. ``--max-minutes``
stops the run (mutmut keeps every verdict reached) when the budget is spent; ``--resume`` goes on.

Usage: python tools/mutation.py [--only metrics|splits|manifest|commit ...] [--modules NAME ...]
                                [--jobs N] [--workdir DIR] [--max-minutes M] [--survivors]
                                [--resume | --recheck | --report-only] [--mutants GLOB ...]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
DEFAULT_WORKDIR = Path(os.environ.get("MUTATION_DIR", "/tmp/pickeval-mutation"))
CLASSIFIED = Path(__file__).with_name("mutation_survivors.toml")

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
    # Every mutant runs a new pytest session in a fork of the one that built the session fixtures
    # (tests/conftest.py: the simulated lake, once): keep that session's temporary folders, which
    # pytest would otherwise remove three sessions later, and drop those of passing tests.
    "-o",
    "tmp_path_retention_count=1000000",
    "-o",
    "tmp_path_retention_policy=failed",
)
# How long mutmut gets to stop its workers and store its verdicts after the budget's SIGINT.
STOP_GRACE_S = 120


@dataclass(frozen=True)
class Selection:
    """The tests a module's mutants run: files or folders, less some tests by their full names
    (pytest -k matches substrings: a part of a name would leave out every test containing it)."""

    tests: tuple[str, ...]
    leave_out: tuple[str, ...] = ()


@dataclass(frozen=True)
class Target:
    name: str
    mutate: tuple[str, ...]  # globs of files to mutate, relative to the checkout
    selection: Selection  # the tests that own them
    narrow: tuple[tuple[str, Selection], ...] = ()  # per module path, a narrower selection
    # mutmut forks each mutant's test run from its main process by default. A test that opens a
    # Delta table starts delta-rs's tokio runtime there, and in every forked child it panics
    # ("Forked process detected"): each mutant fails at once and counts as killed. The lake's
    # targets fork from a server process that runs no test.
    isolation: str = "fork"

    def modules(self) -> tuple[str, ...]:
        """The files the globs name that hold a function (mutmut mutates only functions)."""
        found = {
            path.relative_to(ROOT).as_posix()
            for pattern in self.mutate
            for path in ROOT.glob(pattern)
            if path.suffix == ".py" and "def " in path.read_text()
        }
        return tuple(sorted(found))

    def selection_of(self, module: str) -> Selection:
        return dict(self.narrow).get(module, self.selection)


# The slowest test of tests/metrics (32 s, 100 replicate runs): it tells a 95 % from a 90 % interval
# and runs for every mutant of the bootstrap's functions that survives the faster tests. The
# percentile and BCa tests of test_intervals.py check the same levels against np.quantile and scipy.
_COVERAGE_TEST = "test_coverage_tells_a_95_from_a_90_percent_interval"
_BOOTSTRAP_TESTS = Selection(
    (
        "tests/metrics/test_bootstrap.py",
        "tests/metrics/test_intervals.py",
        "tests/metrics/test_mutants_bootstrap.py",
        "tests/metrics/test_mutants_auc_bootstrap.py",
    ),
    leave_out=(_COVERAGE_TEST,),
)
# The split tests on the suite's session lake (tests/conftest.py), which the simulator builds in a
# minute and which mutmut's forked sessions do not share reliably; hand-built lakes cover the same.
_SESSION_LAKE_SPLIT_TESTS = (
    "test_a_stored_split_never_straddles_scenes_and_is_stable",
    "test_new_picks_get_a_role_by_the_same_rule_and_old_ones_stay",
    "test_another_rule_under_an_existing_name_is_refused",
    "test_unknown_split_names_the_ones_there_are",
    "test_a_simulated_lake_split_by_tote_never_straddles_a_tote",
)

_COMMIT_TESTS = (
    "tests/lake/test_transaction.py",
    "tests/lake/test_mutants_transaction.py",
    "tests/lake/test_mutants_transaction_s3.py",
    "tests/lake/test_s3_takeover.py",
    "tests/lake/test_mutants_snapshot.py",
    "tests/lake/test_commit_cost.py",
    "tests/lake/test_durable.py",
    "tests/lake/test_manifest.py",
    "tests/lake/test_mutants_manifest.py",
    "tests/lake/test_migrate.py",
    "tests/lake/test_time_travel.py",
    "tests/lake/test_check.py",
)

TARGETS = (
    Target(
        "metrics",
        ("pickeval/metrics/*",),
        Selection(("tests/metrics",)),
        narrow=(
            ("pickeval/metrics/auc_bootstrap.py", _BOOTSTRAP_TESTS),
            ("pickeval/metrics/bootstrap.py", _BOOTSTRAP_TESTS),
            ("pickeval/metrics/resample.py", _BOOTSTRAP_TESTS),
            # Every metric calls its checks: the whole of tests/metrics would run for each mutant.
            ("pickeval/metrics/_checks.py", Selection(("tests/metrics/test_mutants_checks.py",))),
            (
                "pickeval/metrics/power.py",
                Selection(("tests/metrics/test_power.py", "tests/metrics/test_mutants_power.py")),
            ),
            (
                "pickeval/metrics/ranking.py",
                Selection(
                    (
                        "tests/metrics/test_ranking.py",
                        "tests/metrics/test_mutants_ranking.py",
                        "tests/metrics/test_curves.py",
                        "tests/metrics/test_mutants_curves.py",
                        "tests/metrics/test_delong.py",
                    )
                ),
            ),
        ),
    ),
    Target(
        "splits",
        ("pickeval/splits/*",),
        Selection(("tests/splits",), leave_out=_SESSION_LAKE_SPLIT_TESTS),
        isolation="forkserver",
    ),
    Target(
        "manifest",
        ("pickeval/lake/manifest.py",),
        Selection(("tests/lake/test_manifest.py", "tests/lake/test_mutants_manifest.py")),
        isolation="forkserver",
    ),
    # The commit code since the lake's tables are Delta tables: the transaction (the pending note,
    # the tables' commits, the manifest's commit, the rollback, the S3 claim) and the snapshot that
    # reads the manifest table back. Every write of the lake runs them: only the lake's own tests
    # on hand-built lakes run (a second apiece), and the S3 claim's and take-over's on moto with
    # small commits (tests/ingest/test_s3_ingest.py ingests for 85 s).
    Target(
        "commit",
        ("pickeval/lake/transaction.py", "pickeval/lake/snapshot.py"),
        Selection(_COMMIT_TESTS),
        isolation="forkserver",
    ),
)


@dataclass(frozen=True)
class ModuleScore:
    module: str
    mutants: int
    killed: int
    survivors: tuple[str, ...]
    equivalent: tuple[str, ...]  # the survivors classified equivalent or harmless
    unchecked: int

    @property
    def survived(self) -> int:
        return len(self.survivors)

    @property
    def gaps(self) -> tuple[str, ...]:
        """Survivors no reason classifies: a test should kill them."""
        known = set(self.equivalent)
        return tuple(s for s in self.survivors if s not in known)

    @property
    def score(self) -> float:
        """Killed among the mutants checked (an interrupted run leaves some unchecked: "other")."""
        checked = self.killed + self.survived
        return self.killed / checked if checked else math.nan

    @property
    def score_without_equivalent(self) -> float:
        """Killed among the mutants checked that a test could tell from the code."""
        checked = self.killed + len(self.gaps)
        return self.killed / checked if checked else math.nan


def module_folder(workdir: Path, target: Target, module: str) -> Path:
    return workdir / target.name / Path(module).stem / "repo"


def module_name(module: str) -> str:
    """The dotted name mutmut's mutant names start with."""
    return module.removesuffix(".py").replace("/", ".")


def setup_cfg(module: str, selection: Selection, *, isolation: str = "fork") -> str:
    def lines(key: str, values: tuple[str, ...]) -> str:
        return f"{key}=\n" + "".join(f"    {v}\n" for v in values)

    leave_out = ("-k", " and ".join(f"not {n}" for n in selection.leave_out)) if selection.leave_out else ()
    return (
        "[mutmut]\n"
        + lines("source_paths", ("pickeval",))
        + lines("only_mutate", (module,))
        + lines("pytest_add_cli_args_test_selection", selection.tests)
        + lines("pytest_add_cli_args", PYTEST_ARGS + leave_out)
        + "use_git_change_detection=false\n"
        + f"process_isolation={isolation}\n"
    )


def _copy_checkout(repo: Path) -> None:
    """The package, the tests and pyproject.toml as they are in the checkout now; tests that the
    checkout no longer has are removed (also from the copy mutmut runs, ``mutants/tests``)."""
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", ".pytest_cache")
    for stale in (repo / "tests", repo / "mutants" / "tests"):
        if stale.exists():
            shutil.rmtree(stale)
    # copy2 keeps each file's mtime: mutmut regenerates the mutants of the mutated file only when
    # its source is newer than them, and keeps the verdicts of the functions whose code is unchanged.
    shutil.copytree(ROOT / "pickeval", repo / "pickeval", ignore=ignore, dirs_exist_ok=True)
    shutil.copytree(ROOT / "tests", repo / "tests", ignore=ignore)
    shutil.copy2(ROOT / "pyproject.toml", repo / "pyproject.toml")
    if "mutmut" in tomllib.loads((repo / "pyproject.toml").read_text()).get("tool", {}):
        raise SystemExit(
            "pyproject.toml has a [tool.mutmut] table: remove it, tools/mutation.py configures mutmut"
        )


def prepare(target: Target, module: str, workdir: Path) -> Path:
    """A fresh copy of the checkout for one module, with mutmut's setup.cfg (pyproject.toml has no
    [tool.mutmut] table); shared/ beside it as beside the checkout."""
    repo = module_folder(workdir, target, module)
    if repo.parent.exists():
        shutil.rmtree(repo.parent)
    repo.mkdir(parents=True)
    _copy_checkout(repo)
    cfg = setup_cfg(module, target.selection_of(module), isolation=target.isolation)
    (repo / "setup.cfg").write_text(cfg)
    if SHARED.exists():
        # tests/support/shared.py looks for shared/ beside the tests' root, which is repo/mutants
        (repo / "shared").symlink_to(SHARED, target_is_directory=True)
    return repo


def run_mutmut(repo: Path, *, jobs: int, names: tuple[str, ...], budget_s: float | None) -> int | None:
    """mutmut's exit status, or None when the budget ran out and the run was stopped."""
    mutmut = Path(sys.executable).with_name("mutmut")
    if not mutmut.exists():
        raise SystemExit(f"{mutmut} not found: install the extra with pip install -e '.[mutation]'")
    # The folder must exist before Python starts: a missing PYTHONPATH entry is cached as having no
    # finder, and the installed (unmutated) package would be imported instead.
    (repo / "mutants").mkdir(exist_ok=True)
    env = dict(os.environ, PYTHONPATH=str(repo / "mutants"), CI="")
    cmd = ["nice", "-n", "19", str(mutmut), "run", "--max-children", str(jobs), *names]
    # A session of its own, so that a run stopped the hard way takes its workers with it.
    proc = subprocess.Popen(cmd, cwd=repo, env=env, start_new_session=True)
    try:
        return proc.wait(timeout=budget_s)
    except subprocess.TimeoutExpired:
        # On SIGINT mutmut stops its workers and keeps every verdict it has stored (one per mutant,
        # saved as it comes); the mutants it had not finished stay unchecked.
        proc.send_signal(signal.SIGINT)
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(timeout=STOP_GRACE_S)
        # Whatever of the run's session is left (mutmut ignoring the interrupt, a worker it left
        # behind) goes with it.
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        return None


def _metas(repo: Path) -> list[Path]:
    return sorted((repo / "mutants").rglob("*.py.meta"))


def _load_meta(meta: Path) -> dict[str, object]:
    """A mutmut result file; a run in progress rewrites it after every mutant, so a read can meet
    it half written: read it again."""
    for _ in range(20):
        try:
            data: dict[str, object] = json.loads(meta.read_text())
            return data
        except json.JSONDecodeError:
            time.sleep(0.1)
    raise SystemExit(f"{meta} is not a mutmut result file (not JSON)")


def _codes(meta: Path) -> dict[str, int | None]:
    codes: dict[str, int | None] = _load_meta(meta)["exit_code_by_key"]  # type: ignore[assignment]
    return codes


def verdicts(repo: Path) -> dict[str, int | None]:
    """Every mutant's stored exit code (None: not checked), over the folder's mutated files."""
    found: dict[str, int | None] = {}
    for meta in _metas(repo):
        found.update(_codes(meta))
    return found


def restore_kills(repo: Path, before: dict[str, int | None]) -> int:
    """Put back the kills that mutmut reset (a new test selection makes it reset every verdict):
    tests were only added, so a mutant killed before is killed still. Returns how many."""
    restored = 0
    for meta in _metas(repo):
        data = json.loads(meta.read_text())
        codes: dict[str, int | None] = data["exit_code_by_key"]
        for key, code in codes.items():
            old = before.get(key)
            if code is None and old in KILLED_CODES:
                codes[key] = old
                restored += 1
        meta.write_text(json.dumps(data, indent=4))
    return restored


def classified() -> dict[str, str]:
    """Mutant name -> class, from tools/mutation_survivors.toml (each class says why)."""
    if not CLASSIFIED.exists():
        return {}
    data = tomllib.loads(CLASSIFIED.read_text())
    classes: dict[str, str] = data.get("classes", {})
    survivors: dict[str, str] = data.get("survivors", {})
    unknown = sorted({c for c in survivors.values() if c not in classes})
    if unknown:
        raise SystemExit(f"{CLASSIFIED}: survivors classified as {unknown}, which [classes] does not define")
    return survivors


def collect(repo: Path, known: dict[str, str]) -> list[ModuleScore]:
    """Per mutated file, the verdicts mutmut stored in its ``.meta`` file."""
    scores = []
    for meta in _metas(repo):
        codes = _codes(meta)
        if not codes:
            continue
        module = str(meta.relative_to(repo / "mutants")).removesuffix(".meta")
        killed = sum(1 for c in codes.values() if c in KILLED_CODES)
        survivors = tuple(sorted(k for k, c in codes.items() if c in SURVIVED_CODES))
        equivalent = tuple(s for s in survivors if s in known)
        unchecked = len(codes) - killed - len(survivors)
        scores.append(ModuleScore(module, len(codes), killed, survivors, equivalent, unchecked))
    return scores


def _percent(score: float) -> str:
    return f"{score:>6.1%}" if math.isfinite(score) else f"{'-':>6}"


def table(scores: list[ModuleScore]) -> str:
    width = max([len("module"), *(len(s.module) for s in scores)])
    head = (
        f"{'module':<{width}}  {'mutants':>7}  {'killed':>6}  {'survived':>8}  {'equivalent':>10}  "
        f"{'real':>4}  {'other':>5}  {'score':>6}  {'w/o eq':>6}"
    )

    def row(s: ModuleScore) -> str:
        return (
            f"{s.module:<{width}}  {s.mutants:>7}  {s.killed:>6}  {s.survived:>8}  {len(s.equivalent):>10}  "
            f"{len(s.gaps):>4}  {s.unchecked:>5}  {_percent(s.score)}  {_percent(s.score_without_equivalent)}"
        )

    total = ModuleScore(
        "total",
        sum(s.mutants for s in scores),
        sum(s.killed for s in scores),
        tuple(n for s in scores for n in s.survivors),
        tuple(n for s in scores for n in s.equivalent),
        sum(s.unchecked for s in scores),
    )
    rule = "-" * len(head)
    return "\n".join([head, rule, *(row(s) for s in scores), rule, row(total)])


def _chosen_modules(args: argparse.Namespace) -> list[tuple[Target, str]]:
    targets = [t for t in TARGETS if not args.only or t.name in args.only]
    chosen = [(t, m) for t in targets for m in t.modules()]
    if args.modules:
        wanted = set(args.modules)
        chosen = [(t, m) for t, m in chosen if Path(m).stem in wanted or m in wanted]
        missing = wanted - {Path(m).stem for _, m in chosen} - {m for _, m in chosen}
        if missing:
            names = ", ".join(Path(m).stem for t in targets for m in t.modules())
            raise SystemExit(f"--modules: no module {', '.join(sorted(missing))}; there are {names}")
    return chosen


def _names_for(module: str, globs: list[str]) -> tuple[str, ...]:
    prefix = module_name(module) + "."
    return tuple(g for g in globs if g.startswith(prefix))


def _run_module(
    target: Target, module: str, args: argparse.Namespace, budget_s: float | None, known: dict[str, str]
) -> str:
    """Run (or recheck) one module; returns what happened, for the log."""
    repo = module_folder(args.workdir, target, module)
    selection = target.selection_of(module)
    print(f"mutation: {module} with {', '.join(selection.tests)}", flush=True)
    names = _names_for(module, args.mutants)
    before: dict[str, int | None] = {}
    if args.recheck:
        if not repo.is_dir():
            return f"no earlier run in {repo} to recheck: run it without --recheck first"
        before = verdicts(repo)
        survivors = sorted(k for k, c in before.items() if c in SURVIVED_CODES)
        # A survivor classified equivalent is known to pass every test: --all-survivors reruns it too.
        names = tuple(k for k in survivors if args.all_survivors or k not in known)
        if not names:
            return f"no survivors to recheck ({len(survivors)} classified equivalent)"
        print(f"mutation: rechecking {len(names)} of {len(survivors)} survivors (the rest are classified)")
        _copy_checkout(repo)
        (repo / "setup.cfg").write_text(setup_cfg(module, selection, isolation=target.isolation))
        # mutmut traces only new tests for which functions they call: a test changed since would
        # keep its old record and not be run for the functions it now covers. Trace them all again.
        (repo / "mutants" / "mutmut-stats.json").unlink(missing_ok=True)
    elif not ((args.resume or names) and repo.is_dir()):
        repo = prepare(target, module, args.workdir)
    code = run_mutmut(repo, jobs=args.jobs, names=names, budget_s=budget_s)
    if before:
        restored = restore_kills(repo, before)
        if restored:
            print(f"mutation: {restored} earlier kills kept (mutmut reset them for a new selection)")
    if code is None:
        return "stopped: the time budget ran out (--resume goes on)"
    return "done" if code == 0 else f"mutmut exited {code} (see {repo})"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", action="append", choices=[t.name for t in TARGETS])
    parser.add_argument(
        "--modules",
        nargs="+",
        default=[],
        metavar="NAME",
        help="only these modules, by file stem (auc_bootstrap) or path (pickeval/metrics/auc_bootstrap.py)",
    )
    parser.add_argument("--jobs", type=int, default=int(os.environ.get("MUTATION_JOBS", "2")))
    parser.add_argument("--workdir", type=Path, default=DEFAULT_WORKDIR)
    parser.add_argument(
        "--max-minutes",
        type=float,
        default=None,
        help="stop when this much time is spent (verdicts so far are kept; --resume goes on)",
    )
    parser.add_argument("--survivors", action="store_true", help="list the unclassified survivors")
    parser.add_argument(
        "--all-survivors",
        action="store_true",
        help="list every survivor and its class; with --recheck, rerun the classified ones too",
    )
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--report-only", action="store_true", help="read the last run's results, run nothing")
    mode.add_argument("--resume", action="store_true", help="go on with the mutants a run left unchecked")
    mode.add_argument(
        "--recheck",
        action="store_true",
        help="run only the last run's survivors again, against the checkout's current tests",
    )
    parser.add_argument(
        "--mutants",
        action="append",
        default=[],
        metavar="GLOB",
        help="check only these mutants (mutmut names, e.g. 'pickeval.metrics.resample.*'); implies --resume",
    )
    args = parser.parse_args(argv)
    chosen = _chosen_modules(args)
    known = classified()
    if args.mutants:
        strays = [g for g in args.mutants if not any(_names_for(m, [g]) for _, m in chosen)]
        if strays:
            raise SystemExit(f"--mutants: {', '.join(strays)} names no mutant of the chosen modules")
        chosen = [(t, m) for t, m in chosen if _names_for(m, args.mutants)]
    deadline = time.monotonic() + args.max_minutes * 60 if args.max_minutes is not None else None
    failed = False
    scores: list[ModuleScore] = []
    for target, module in chosen:
        if not args.report_only:
            budget = None if deadline is None else deadline - time.monotonic()
            if budget is not None and budget <= 0:
                print(f"mutation: {module} not run: the time budget is spent (--resume goes on)")
            else:
                outcome = _run_module(target, module, args, budget, known)
                print(f"mutation: {module}: {outcome}", flush=True)
                failed |= outcome.startswith(("mutmut exited", "no earlier run"))
        repo = module_folder(args.workdir, target, module)
        if repo.is_dir():
            scores += collect(repo, known)
    print(table(scores))
    for s in scores:
        listed = s.survivors if args.all_survivors else s.gaps if args.survivors else ()
        for name in listed:
            print(f"survived: {name}" + (f"  [{known[name]}]" if name in known else ""))
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
