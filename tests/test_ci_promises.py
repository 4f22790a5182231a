"""In CI (``CI=true``), a missing promised dependency (Chromium, torch, Ray) fails the run: here up
front, and in every test that skips for want of one (`tests.support.promised`)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from tests.support import promised
from tests.support.promised import missing_promised, promised_in
from tests.support.shared import in_ci

REPO = Path(__file__).resolve().parents[1]


def test_ci_has_every_promised_dependency() -> None:
    missing = missing_promised()
    if not in_ci():
        pytest.skip(f"not CI; missing here: {missing or 'nothing'}")
    assert not missing, "CI=true promises them: " + "; ".join(f"{n}: {fix}" for n, fix in missing.items())


def test_the_suite_runs_the_hooks_that_fail_a_missing_promise(request: pytest.FixtureRequest) -> None:
    hooks = request.config.pluginmanager.hook
    for name, hook in (
        ("pytest_runtest_makereport", promised.pytest_runtest_makereport),
        ("pytest_make_collect_report", promised.pytest_make_collect_report),
    ):
        assert hook in [impl.function for impl in getattr(hooks, name).get_hookimpls()], name


@pytest.mark.parametrize(
    ("reason", "promised"),
    [
        ("could not import 'torch': No module named 'torch'", "torch"),  # pytest.importorskip
        ("torch is not installed", "torch"),
        ("the deep model's examples need the extra `deep` (torch, safetensors)", "torch"),
        ("Ray is not installed (pip install 'pickeval[ray]')", "ray"),
        ("moto is not installed (pip install 'moto[server]')", "moto"),
        ("no chromium on PATH: `apt-get install chromium` (.ci/run installs it)", "chromium"),
        ("systemd-analyze is not installed here", None),
        ("reads /proc", None),
        ("an array of no rows", None),
        ("not CI; missing here: nothing", None),
    ],
)
def test_skip_reasons_are_told_apart(reason: str, promised: str | None) -> None:
    assert promised_in(reason) == promised


SKIPPING = """
    import pytest

    pytest.importorskip("torch.not_a_module")  # stands for torch missing: the module skips itself


    def test_never_collected() -> None:
        pass
"""
SKIPPING_TESTS = """
    import pytest

    @pytest.mark.skipif(True, reason="Ray is not installed (pip install 'pickeval[ray]')")
    def test_on_ray() -> None:
        pass


    def test_in_a_browser() -> None:
        pytest.skip("no chromium on PATH")


    @pytest.mark.skipif(True, reason="systemd-analyze is not installed here")
    def test_an_honest_skip() -> None:
        pass
"""


def _pytest(folder: Path, *, ci: bool) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k != "CI"} | ({"CI": "true"} if ci else {})
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")])
    command = [sys.executable, "-m", "pytest", "-q", "-rA", "-p", "no:cacheprovider", str(folder)]
    return subprocess.run(command, cwd=folder, env=env, capture_output=True, text=True, timeout=300)


def test_ci_fails_a_skip_for_want_of_a_promise_and_keeps_other_skips(tmp_path: Path) -> None:
    for folder, body in (("module", SKIPPING), ("tests", SKIPPING_TESTS)):
        (tmp_path / folder).mkdir()
        (tmp_path / folder / "conftest.py").write_text(
            "from tests.support.promised import pytest_make_collect_report, pytest_runtest_makereport\n"
        )
        (tmp_path / folder / f"test_{folder}.py").write_text(textwrap.dedent(body))
    elsewhere = _pytest(tmp_path, ci=False)
    assert elsewhere.returncode == 0, elsewhere.stdout
    assert "4 skipped" in elsewhere.stdout, elsewhere.stdout
    tests = _pytest(tmp_path / "tests", ci=True)
    assert tests.returncode == 1, tests.stdout
    assert "1 failed, 1 skipped, 1 error" in tests.stdout, tests.stdout  # the error: a skipif at setup
    assert "CI=true promises ray" in tests.stdout and "CI=true promises chromium" in tests.stdout
    module = _pytest(tmp_path / "module", ci=True)  # skipped itself at import: the run stops there
    assert module.returncode == pytest.ExitCode.INTERRUPTED, module.stdout
    assert "ERROR test_module.py - CI=true promises torch" in module.stdout, module.stdout
