"""The suite under pytest-xdist (``make test``: ``pytest -n auto --dist loadgroup``): what a session
fixture builds through `shared` is built once for all the workers, a module-scoped fixture's tests share
one worker, and tests of Ray or Chromium run on one worker (`tests.support.once`, `tests.support.workers`).
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

CONFTEST = """
    from pathlib import Path

    import pytest

    from tests.support.once import run_folder, shared, use_run_folder
    from tests.support.workers import pytest_collection_modifyitems

    BUILDS = Path(__file__).parent / "builds.log"


    @pytest.fixture(scope="session", autouse=True)
    def _built_once_per_run(tmp_path_factory):
        use_run_folder(run_folder(tmp_path_factory))


    @pytest.fixture(scope="session")
    def built(tmp_path_factory):
        def make():
            import time

            with BUILDS.open("a") as log:
                log.write("session\\n")
            time.sleep(1.0)  # long enough that the other worker asks while this one builds
            folder = tmp_path_factory.mktemp("built")
            (folder / "made").write_text("once")
            return folder

        return shared("built", make)
"""

TESTS = """
    import os

    import pytest

    from conftest import BUILDS


    @pytest.fixture(scope="module")
    def per_module():
        with BUILDS.open("a") as log:
            log.write("module\\n")
        return os.environ["PYTEST_XDIST_WORKER"]


    @pytest.mark.parametrize("k", range(8))
    def test_uses_the_session_build(built, k):
        assert (built / "made").read_text() == "once"


    @pytest.mark.parametrize("k", range(6))
    def test_uses_the_module_fixture(per_module, k):
        assert per_module == os.environ["PYTEST_XDIST_WORKER"]


    @pytest.mark.skipif(False, reason="Ray is not installed (pip install 'pickeval[ray]')")
    @pytest.mark.parametrize("k", range(6))
    def test_on_ray(k):
        pass
"""


def test_two_workers_build_once_and_keep_groups_together(tmp_path: Path) -> None:
    (tmp_path / "conftest.py").write_text(textwrap.dedent(CONFTEST))
    (tmp_path / "test_spread.py").write_text(textwrap.dedent(TESTS))
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")])
    xdist = ["-n", "2", "--dist", "loadgroup", f"--basetemp={tmp_path / 'base'}"]
    done = subprocess.run(
        [sys.executable, "-m", "pytest", "-v", "-p", "no:cacheprovider", *xdist, str(tmp_path)],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    assert "20 passed" in done.stdout, done.stdout
    workers: dict[str, set[str]] = {}
    for worker, name in re.findall(r"\[(gw\d)\] .*? PASSED (?:\S+::)?(test_\w+)", done.stdout):
        workers.setdefault(name, set()).add(worker)
    assert workers["test_uses_the_session_build"] == {"gw0", "gw1"}, done.stdout  # both asked for it
    assert len(workers["test_uses_the_module_fixture"]) == 1, done.stdout
    assert len(workers["test_on_ray"]) == 1, done.stdout
    assert sorted((tmp_path / "builds.log").read_text().split()) == ["module", "session"]
