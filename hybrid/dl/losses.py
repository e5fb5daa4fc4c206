"""Winner-take-all Laplace regression and mode classification (HiVT), plus the val accuracy sums."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from hybrid.dl.model import ModelOutput


def displacement_errors(
    location: torch.Tensor, future: torch.Tensor, valid: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """ADE over the valid steps and FDE at the last valid step, per mode: `[N, K]` each.

    Rows without a valid step get zeros; callers drop them.
    """
    errors = torch.linalg.vector_norm(location - future[:, None], dim=-1)  # [N, K, F]
    weights = valid[:, None].to(errors.dtype)
    ade = (errors * weights).sum(-1) / weights.sum(-1).clamp(min=1.0)
    steps = torch.arange(valid.shape[1], device=valid.device)
    last = torch.where(valid, steps, -1).amax(dim=1).clamp(min=0)  # [N]
    fde = errors.gather(2, last[:, None, None].expand(-1, errors.shape[1], 1)).squeeze(-1)
    return ade, fde


def laplace_nll(location: torch.Tensor, scale: torch.Tensor, target: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """Mean negative log-likelihood of `target [N, F, 2]` under one mode's Laplace `[N, F, 2]`."""
    nll = (torch.log(2 * scale) + (target - location).abs() / scale).sum(-1)  # [N, F]
    weights = valid.to(nll.dtype)
    return (nll * weights).sum() / weights.sum().clamp(min=1.0)


def trajectory_loss(
    output: ModelOutput, future: torch.Tensor, future_valid: torch.Tensor, winner_criterion: str, mode_target: str
) -> dict[str, torch.Tensor]:
    """Laplace NLL of the best mode + cross-entropy of the logits against the best mode.

    The best mode is the one closest to the ground truth by endpoint (FDE) or ADE. The soft
    target is HiVT's softmax of the negative error over the modes; the hard one is the winner.
    """
    has_future = future_valid.any(dim=1)
    location, scale, logits = output.location[has_future], output.scale[has_future], output.logits[has_future]
    future, future_valid = future[has_future], future_valid[has_future]
    if location.shape[0] == 0:
        zero = output.location.sum() * 0.0  # keeps the graph, so an empty batch still backpropagates
        return {"loss": zero, "regression": zero, "classification": zero}
    ade, fde = displacement_errors(location.detach(), future, future_valid)
    error = fde if winner_criterion == "endpoint" else ade
    best = error.argmin(dim=1)
    rows = torch.arange(location.shape[0], device=location.device)
    regression = laplace_nll(location[rows, best], scale[rows, best], future, future_valid)
    if mode_target == "soft":
        target = torch.softmax(-error, dim=1)
        classification = -(target * F.log_softmax(logits, dim=1)).sum(1).mean()
    else:
        classification = F.cross_entropy(logits, best)
    return {"loss": regression + classification, "regression": regression, "classification": classification}


def accuracy_sums(
    location: torch.Tensor,
    future: torch.Tensor,
    future_valid: torch.Tensor,
    scored: torch.Tensor,
    miss_threshold: float,
) -> torch.Tensor:
    """Sums of minADE, minFDE, misses and the count over the scored agents, for pooling over batches.

    Same convention as `hybrid.eval.metrics`: the best mode has the smallest FDE, minADE is its ADE.
    """
    ade, fde = displacement_errors(location[scored], future[scored], future_valid[scored])
    if fde.shape[0] == 0:
        return location.new_zeros(4)
    best = fde.argmin(dim=1, keepdim=True)
    min_fde, min_ade = fde.gather(1, best).squeeze(1), ade.gather(1, best).squeeze(1)
    return torch.stack(
        [
            min_ade.sum(),
            min_fde.sum(),
            (min_fde > miss_threshold).sum().to(min_fde.dtype),
            min_fde.new_tensor(float(min_fde.shape[0])),
        ]
    )
