"""What the command's start imports: `pickeval --help` and `pickeval version` answer without the
layers' numerics (OpenCV, the features pipeline, the lake), which the commands import when they run.
Timed in bench/cli_start.py, never here: these tests look at the modules a fresh process loaded."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]

# Run as the `pickeval` script runs, then list what the process imported.
_PROBE = """
import json, sys
from pickeval.cli import main
sys.argv = ["pickeval", *ARGS]
try:
    main()
except SystemExit:
    pass
sys.stdout.flush()
print("\\n" + json.dumps(sorted(sys.modules)))
"""

HEAVY = ("cv2", "pickeval.features.pipeline", "pickeval.features.crops", "pickeval.lake", "pyarrow", "numpy")


def _imported(*args: str) -> tuple[str, set[str]]:
    code = _PROBE.replace("ARGS", repr(list(args)))
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True, timeout=120
    )
    output, _, modules = done.stdout.rstrip("\n").rpartition("\n")
    return output, set(json.loads(modules))


@pytest.mark.parametrize("args", [("--help",), ("version",)])
def test_help_and_version_import_neither_opencv_nor_the_features_pipeline(args: tuple[str, ...]) -> None:
    output, modules = _imported(*args)
    assert ("ingest" in output) if args == ("--help",) else ("pickeval" in output), output
    loaded = sorted(
        m for m in modules if m.split(".")[0] in ("cv2", "numpy", "pyarrow") or m.startswith(HEAVY)
    )
    assert not loaded, f"`pickeval {' '.join(args)}` imported {loaded}"


def test_the_features_help_still_shows_the_defaults_of_feature_config() -> None:
    from pickeval.features.config import FeatureConfig

    output, modules = _imported("features", "--help")
    defaults = FeatureConfig()
    assert f"(default {defaults.crop_size})" in output and f"(default {defaults.padding_px})" in output
    assert "cv2" not in modules


def test_the_features_package_gives_its_names_when_first_used() -> None:
    import pickeval.features as features

    assert sorted(features.__all__) == sorted(features.__dir__())
    for name in features.__all__:
        assert getattr(features, name) is not None, name
    with pytest.raises(AttributeError, match="no attribute 'compute_feature'"):
        _ = features.compute_feature
