"""MultiMAE's multimodal masking: a fixed budget of visible tokens, shared out by a Dirichlet draw.

Per sample, the shares of the visible-token budget per modality come from a symmetric Dirichlet
(``alpha = 1``: every split equally likely), so the encoder sometimes sees mostly RGB, sometimes mostly
depth, and must predict the rest across modalities. The budget is fixed (MultiMAE: 98 visible of the
588 tokens of three modalities at 224 px, a sixth) and met exactly: the shares become whole token counts
by largest remainders, capped at each modality's token count, the surplus of a capped modality going to
the others. Which tokens of a modality are visible is uniform at random. All draws come from the
caller's ``torch.Generator``, so a seed fixes the masks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import torch

from pickeval.errors import ConfigError

if TYPE_CHECKING:
    from collections.abc import Mapping

VISIBLE_SHARE = 1 / 6
"""MultiMAE's budget: 98 of 588 tokens at 224 px with three modalities."""


def visible_budget(total_tokens: int, *, share: float = VISIBLE_SHARE) -> int:
    """Visible tokens for ``total_tokens`` patch tokens: ``round(share * total)``, at least 1."""
    if total_tokens < 1 or not 0 < share <= 1:
        msg = f"a visible budget needs tokens and a share in (0, 1], got {total_tokens} tokens, share {share}"
        raise ConfigError(msg)
    return max(1, min(total_tokens, round(share * total_tokens)))


def sample_gamma(shape: tuple[int, ...], alpha: float, *, generator: torch.Generator) -> torch.Tensor:
    """Gamma(alpha, 1) draws from ``generator`` (Marsaglia-Tsang; boosted for alpha < 1).

    ``torch.distributions`` takes no generator, hence this: masks must follow the training seed.
    """
    if not alpha > 0 or not math.isfinite(alpha):
        msg = f"the Dirichlet alpha must be positive and finite, got {alpha}"
        raise ConfigError(msg)
    device = generator.device
    a = alpha + 1.0 if alpha < 1 else alpha
    d = a - 1.0 / 3.0
    c = 1.0 / math.sqrt(9.0 * d)
    out = torch.empty(shape, device=device)
    done = torch.zeros(shape, dtype=torch.bool, device=device)
    while not bool(done.all()):
        x = torch.randn(shape, generator=generator, device=device)
        v = (1.0 + c * x) ** 3
        u = torch.rand(shape, generator=generator, device=device)
        log_v = torch.log(v.clamp(min=1e-30))
        accept = (v > 0) & (torch.log(u) < 0.5 * x * x + d - d * v + d * log_v) & ~done
        out[accept] = (d * v)[accept]
        done |= accept
    if alpha < 1:
        u = torch.rand(shape, generator=generator, device=device)
        out = out * u ** (1.0 / alpha)
    return out


def sample_dirichlet(batch: int, parts: int, alpha: float, *, generator: torch.Generator) -> torch.Tensor:
    """``(batch, parts)`` draws of a symmetric Dirichlet(alpha): rows of non-negative shares summing to 1."""
    gamma = sample_gamma((batch, parts), alpha, generator=generator)
    return gamma / gamma.sum(dim=1, keepdim=True).clamp(min=1e-30)


def allot(shares: torch.Tensor, capacity: torch.Tensor, budget: int) -> torch.Tensor:
    """Whole token counts ``(B, M)`` with rows summing to ``budget`` exactly, none above ``capacity``.

    The quotas ``shares * budget`` are capped at the capacities, the excess of a capped modality going to
    the others in proportion to their shares (to their free room where their shares are all zero); then
    the quotas are rounded by largest remainders.
    """
    total = int(capacity.sum())
    if budget > total:
        msg = f"a budget of {budget} visible tokens exceeds the {total} tokens there are"
        raise ConfigError(msg)
    weights = shares.to(torch.float64)
    cap = capacity.to(torch.float64)[None, :].expand_as(weights)
    capped = torch.zeros_like(weights, dtype=torch.bool)
    quota = weights * budget
    for _ in range(weights.shape[1]):
        over = (quota > cap) & ~capped
        if not bool(over.any()):
            break
        capped |= over
        rest = budget - torch.where(capped, cap, 0.0).sum(dim=1, keepdim=True)
        free = torch.where(capped, 0.0, weights)
        room = torch.where(capped, 0.0, cap)
        free = torch.where(free.sum(dim=1, keepdim=True) > 0, free, room)
        free = free / free.sum(dim=1, keepdim=True).clamp(min=1e-300)
        quota = torch.where(capped, cap, free * rest)
    counts = torch.minimum(quota.floor().long(), capacity[None, :])
    priority = torch.where(counts < capacity[None, :], quota - counts, -1.0)
    rank = priority.argsort(dim=1, descending=True).argsort(dim=1)
    counts += (rank < (budget - counts.sum(dim=1, keepdim=True))).long()
    # Float rounding can leave a row one off; settle it a token at a time (rarely runs).
    while bool((off := budget - counts.sum(dim=1)).any()):
        room = torch.where(
            off[:, None] > 0, (counts < capacity).to(torch.float64), (counts > 0).to(torch.float64)
        )
        pick = room.argmax(dim=1)
        counts[torch.arange(len(counts)), pick] += off.sign()
    return counts


@dataclass(frozen=True)
class MaskPlan:
    """Which patch tokens the encoder sees, per sample; tokens in modality blocks, as the encoder's.

    ``visible`` ``(B, N)`` is True where the encoder sees the token; ``ids_keep`` ``(B, budget)`` the
    visible positions in ascending order; ``ids_restore`` ``(B, N)`` puts a sequence of the visible tokens
    followed by the hidden ones back into token order (as the official ``ids_restore``).
    """

    modalities: tuple[str, ...]
    token_counts: tuple[int, ...]
    visible_counts: torch.Tensor  # (B, M) long
    visible: torch.Tensor
    ids_keep: torch.Tensor
    ids_restore: torch.Tensor

    @property
    def budget(self) -> int:
        return int(self.ids_keep.shape[1])

    @property
    def total(self) -> int:
        return sum(self.token_counts)

    def span(self, modality: str) -> tuple[int, int]:
        """``(start, end)`` of the modality's tokens in the full sequence."""
        i = self.modalities.index(modality)
        start = sum(self.token_counts[:i])
        return start, start + self.token_counts[i]

    def hidden(self, modality: str) -> torch.Tensor:
        """``(B, n)`` True where a token of ``modality`` is hidden from the encoder (the loss's patches)."""
        start, end = self.span(modality)
        return ~self.visible[:, start:end]

    def keep(self, tokens: torch.Tensor) -> torch.Tensor:
        """The visible tokens ``(B, budget, D)`` of a full ``(B, N, D)`` sequence."""
        index = self.ids_keep[:, :, None].expand(-1, -1, tokens.shape[2])
        return torch.gather(tokens, 1, index)


def sample_masks(
    token_counts: Mapping[str, int],
    budget: int,
    batch: int,
    *,
    generator: torch.Generator,
    alpha: float = 1.0,
    device: torch.device | None = None,
) -> MaskPlan:
    """A `MaskPlan` for ``batch`` samples of modalities with ``token_counts`` tokens each."""
    names = tuple(token_counts)
    sizes = tuple(int(token_counts[m]) for m in names)
    capacity = torch.tensor(sizes, dtype=torch.long, device=generator.device)
    counts = allot(sample_dirichlet(batch, len(names), alpha, generator=generator), capacity, budget)
    blocks = []
    for i, size in enumerate(sizes):
        noise = torch.rand(batch, size, generator=generator, device=generator.device)
        rank = noise.argsort(dim=1).argsort(dim=1)
        blocks.append(rank < counts[:, i : i + 1])
    visible = torch.cat(blocks, dim=1)
    order = torch.argsort((~visible).to(torch.int8), dim=1, stable=True)  # visible first, in order
    target = device if device is not None else generator.device
    return MaskPlan(
        modalities=names,
        token_counts=sizes,
        visible_counts=counts.to(target),
        visible=visible.to(target),
        ids_keep=order[:, :budget].to(target),
        ids_restore=order.argsort(dim=1).to(target),
    )
