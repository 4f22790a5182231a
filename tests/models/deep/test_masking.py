"""Masking: exact visible-token counts, Dirichlet shares, seeded draws."""

from __future__ import annotations

import pytest

pytest.importorskip("torch")

import torch

from pickeval.errors import ConfigError
from pickeval.models.deep.masking import allot, sample_dirichlet, sample_masks, visible_budget

RDS_224 = {"rgb": 196, "depth": 196, "semseg": 196}


def test_the_official_budget_is_a_sixth() -> None:
    assert visible_budget(588) == 98
    assert visible_budget(3 * 36) == 18  # 96-px crops
    assert visible_budget(1) == 1
    with pytest.raises(ConfigError):
        visible_budget(0)


@pytest.mark.parametrize(
    ("counts", "budget"),
    [
        (RDS_224, 98),
        ({"rgb": 36, "depth": 36}, 12),
        ({"rgb": 4, "semseg": 4, "depth": 4}, 11),
        ({"rgb": 9}, 3),
    ],
)
def test_visible_counts_are_exact(counts: dict[str, int], budget: int) -> None:
    g = torch.Generator().manual_seed(7)
    plan = sample_masks(counts, budget, 256, generator=g)
    assert plan.visible.shape == (256, sum(counts.values()))
    assert (plan.visible.sum(dim=1) == budget).all()
    assert (plan.visible_counts.sum(dim=1) == budget).all()
    for i, m in enumerate(counts):
        start, end = plan.span(m)
        seen = plan.visible[:, start:end].sum(dim=1)
        assert torch.equal(seen, plan.visible_counts[:, i])
        assert (seen <= counts[m]).all()
        assert torch.equal(plan.hidden(m), ~plan.visible[:, start:end])
    # ids_keep lists the visible positions; ids_restore undoes "visible first, then hidden"
    assert torch.equal(
        plan.visible.gather(1, plan.ids_keep), torch.ones_like(plan.ids_keep, dtype=torch.bool)
    )
    order = torch.argsort((~plan.visible).to(torch.int8), dim=1, stable=True)
    assert torch.equal(order.gather(1, plan.ids_restore), torch.arange(plan.total).expand(256, -1))


def test_a_full_budget_shows_everything_and_capped_shares_spill_over() -> None:
    g = torch.Generator().manual_seed(0)
    plan = sample_masks({"rgb": 4, "depth": 4}, 8, 16, generator=g)
    assert plan.visible.all()
    counts = allot(torch.tensor([[0.9, 0.1, 0.0]]), torch.tensor([4, 20, 20]), 20)
    assert counts.tolist() == [[4, 16, 0]]
    counts = allot(torch.tensor([[0.5, 0.25, 0.25]]), torch.tensor([100, 100, 100]), 10)
    assert counts.sum() == 10 and counts[0, 0] == 5
    with pytest.raises(ConfigError, match="exceeds"):
        allot(torch.tensor([[1.0]]), torch.tensor([3]), 4)


def test_counts_are_exact_for_uneven_modalities_and_sparse_shares() -> None:
    g = torch.Generator().manual_seed(5)
    capacity = torch.tensor([4, 20, 50])
    for alpha in (0.05, 0.2, 1.0, 5.0):
        counts = allot(sample_dirichlet(5000, 3, alpha, generator=g), capacity, 30)
        assert (counts.sum(dim=1) == 30).all()
        assert (counts <= capacity).all() and (counts >= 0).all()


def test_shares_follow_a_symmetric_dirichlet() -> None:
    """Dirichlet(1, 1, 1): each share has mean 1/3 and variance 1/18; alpha 0.2 concentrates."""
    g = torch.Generator().manual_seed(3)
    shares = sample_dirichlet(20000, 3, 1.0, generator=g)
    torch.testing.assert_close(shares.sum(dim=1), torch.ones(20000))
    assert torch.allclose(shares.mean(dim=0), torch.full((3,), 1 / 3), atol=0.01)
    assert torch.allclose(shares.var(dim=0), torch.full((3,), 1 / 18), atol=0.004)
    sparse = sample_dirichlet(20000, 3, 0.2, generator=g)
    # Var = a_i (a0 - a_i) / (a0^2 (a0 + 1)) = 0.2 * 0.4 / (0.36 * 1.6)
    assert abs(float(sparse[:, 0].var()) - 0.08 / 0.576) < 0.01


def test_masks_follow_the_seed() -> None:
    def draw(seed: int) -> torch.Tensor:
        return sample_masks(RDS_224, 98, 4, generator=torch.Generator().manual_seed(seed)).visible

    assert torch.equal(draw(1), draw(1))
    assert not torch.equal(draw(1), draw(2))
