"""The report section "As the picker": the stored policy rows, never a number the log cannot support."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from pickeval.evaluate.policy_eval import PolicyEvalOptions, evaluate_policies
from pickeval.evaluate.policy_rows import PolicyRow
from pickeval.lake import Lake
from pickeval.reports.as_picker import AS_PICKER_ESTIMATORS, as_picker_section, states_a_rate
from pickeval.reports.content import Report
from pickeval.reports.markdown import render_markdown
from tests.evaluate._bandit_lake import scorer, write_bandit_lake, write_scores

if TYPE_CHECKING:
    from pathlib import Path

GOOD = scorer("good")


def test_no_section_without_a_stored_policy_run(tmp_path: Path) -> None:
    log = write_bandit_lake(tmp_path / "lake", scenes=30, epsilon=1.0)
    assert as_picker_section(Lake(log.root), ["picker"], {}) is None


def test_the_section_prints_each_stored_estimate_or_says_why_not(tmp_path: Path) -> None:
    log = write_bandit_lake(tmp_path / "lake", scenes=400, epsilon=0.5)
    rng = np.random.default_rng(3)
    write_scores(log, GOOD, np.clip(log.p_success + rng.normal(0.0, 0.05, log.p_success.size), 0.0, 1.0))
    run = evaluate_policies(log.root, [GOOD], options=PolicyEvalOptions(n_replicates=100))  # type: ignore[list-item]
    section = as_picker_section(
        Lake(log.root), ["picker", GOOD.info.model_id], {GOOD.info.model_id: "good v1"}
    )
    assert section is not None
    table = section.tables[0]
    assert table.columns[:7] == ("model", "rate", "logged", "IPS", "SNIPS", "DM", "DR")
    assert table.columns[-3:] == ("ESS", "matches", "why")
    assert len(table.rows) == 2 * 7  # picker and good, success and six failure codes
    assert run.run_id in section.paragraphs[0] and "400 logged scenes" in section.paragraphs[0]
    for cells in table.rows:
        mid = "picker" if cells[0] == "picker" else GOOD.info.model_id
        for estimator, cell in zip(AS_PICKER_ESTIMATORS, cells[3:7], strict=True):
            row = run.row(mid, cells[1], estimator)
            if row.status == "ok":
                assert cell == f"{row.estimate:.4f} [{row.low:.4f}, {row.high:.4f}]"
            else:
                assert cell in ("too few to tell", "not estimated")
                assert row.reason in cells[-1] and estimator in cells[-1]
    picker_dm = next(r for r in table.rows if r[0] == "picker" and r[1] == "success")[5]
    assert picker_dm == "not estimated"
    markdown = render_markdown(Report("t", "s", (section,)))
    assert "## As the picker" in markdown and "good v1" in markdown


def _cell(estimator: str, status: str) -> PolicyRow:
    return PolicyRow(
        model_id="m", model_name="m", model_kind="shallow", role="target", rate="success",
        estimator=estimator, estimate=0.9, low=0.89, high=0.91, status=status, reason="", truth=None,
        effective_sample_size=8.0, matches=40, n_scenes=400, n_groups=9, accepted_share=None,
        reward_model_id="m",
    )  # fmt: skip


def test_a_row_stated_by_the_direct_method_alone_is_flagged_small() -> None:
    # DM's interval holds its reward model fixed: narrow, passes the rules, and can be wrong; a row
    # whose weighting estimators are all too few states nothing, whatever DM reads
    dm_only = [_cell("ips", "too_few"), _cell("snips", "too_few"), _cell("dm", "ok"), _cell("dr", "too_few")]
    assert not states_a_rate(dm_only)
    assert states_a_rate([*dm_only[:3], _cell("dr", "ok")])
    assert states_a_rate([_cell("snips", "ok")])
    assert not states_a_rate([_cell("dm", "not_estimated"), _cell("snips", "not_estimated")])
