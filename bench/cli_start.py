"""How fast the ``pickeval`` command starts: ``--help`` and ``version`` against ``python -c pass``.

    python bench/cli_start.py               # 15 rounds
    python bench/cli_start.py --rounds 40

Each round runs the three commands once, in turn, as new processes of this interpreter (``python -m
pickeval.cli``: what the ``pickeval`` script runs), so a load on a shared machine spreads over all
three. The table gives the fastest round (least disturbed) and the median, each command's time over
the interpreter's own start (the ratio) and net of it, its CPU seconds (what the start costs where a
loaded machine makes the wall time wait for a core), and the load average before and after. The
commands run from the temporary folder, so they import the pickeval that ``PYTHONPATH`` or the
install names, never a checkout that happens to be the working folder.
Goal: ``--help`` and ``version`` within 0.3 s (net of nothing: the wall time a user waits).

The start is what a command imports before it can answer: the command tree (typer, click, rich for
the help) and the modules that register commands. ``--help`` and ``version`` need none of the
layers' numerics (numpy, pyarrow, OpenCV): the command modules import those inside the commands.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time

GOAL_S = 0.3

COMMANDS: dict[str, list[str]] = {
    "python -c pass": [sys.executable, "-c", "pass"],
    "pickeval --help": [sys.executable, "-m", "pickeval.cli", "--help"],
    "pickeval version": [sys.executable, "-m", "pickeval.cli", "version"],
}


def start_times(command: list[str]) -> tuple[float, float]:
    """Wall and CPU seconds (user + system) of one run of ``command`` to its exit (the bench exits if
    it fails), from a folder that holds no pickeval (``python -m`` would import a checkout in the
    working folder before the one configured)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.perf_counter()
    done = subprocess.run(command, capture_output=True, check=False, cwd=tempfile.gettempdir())
    seconds = time.perf_counter() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        sys.exit(f"{' '.join(command)} failed ({done.returncode}): {done.stderr.decode()[-500:]}")
    cpu = after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime
    return seconds, cpu


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=15)
    args = parser.parse_args()
    before = load()
    times: dict[str, list[float]] = {name: [] for name in COMMANDS}
    cpus: dict[str, list[float]] = {name: [] for name in COMMANDS}
    for command in COMMANDS.values():  # one untimed round: the page cache holds the files
        start_times(command)
    for _ in range(args.rounds):
        for name, command in COMMANDS.items():
            seconds, cpu = start_times(command)
            times[name].append(seconds)
            cpus[name].append(cpu)
    bare, bare_cpu = min(times["python -c pass"]), min(cpus["python -c pass"])
    print(f"{args.rounds} rounds, load average before {before}, after {load()}")
    print(f"pickeval from {package()}")
    print(
        f"{'command':<18} {'fastest s':>10} {'median s':>10} {'x python':>9} {'net s':>7} {'CPU s':>7}  goal"
    )
    for name, runs in times.items():
        fastest = min(runs)
        goal = "" if name.startswith("python") else ("ok" if fastest < GOAL_S else f"over {GOAL_S} s")
        print(
            f"{name:<18} {fastest:>10.3f} {statistics.median(runs):>10.3f} {fastest / bare:>9.1f}"
            f" {fastest - bare:>7.3f} {min(cpus[name]):>7.3f}  {goal}"
        )
    # On a loaded machine the wall time waits for a core; the CPU time is what the start costs.
    print(
        "CPU time over python's: "
        + ", ".join(
            f"{name} {min(cpus[name]) / bare_cpu:.1f}x" for name in COMMANDS if name.startswith("pickeval")
        )
    )


def package() -> str:
    """The pickeval the commands import (as the runs do: from the temporary folder)."""
    probe = [sys.executable, "-c", "import pickeval, os; print(os.path.dirname(pickeval.__file__))"]
    return subprocess.run(
        probe, capture_output=True, text=True, check=False, cwd=tempfile.gettempdir()
    ).stdout.strip()


if __name__ == "__main__":
    main()
