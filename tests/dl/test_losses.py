import math

import torch

from hybrid.dl.losses import accuracy_sums, displacement_errors, trajectory_loss
from hybrid.dl.model import ModelOutput


def two_mode_output(future: torch.Tensor, offsets: tuple[float, float]) -> ModelOutput:
    """Mode k is the ground truth shifted sideways by `offsets[k]` (a constant ADE = FDE)."""
    shift = torch.tensor([[0.0, offsets[0]], [0.0, offsets[1]]])[None, :, None, :]
    location = future[:, None] + shift
    scale = torch.ones_like(location)
    return ModelOutput(location=location.requires_grad_(), scale=scale, logits=torch.zeros(future.shape[0], 2))


def test_displacement_errors_use_the_last_valid_step():
    future = torch.zeros(1, 4, 2)
    location = torch.zeros(1, 1, 4, 2)
    location[0, 0, :, 0] = torch.tensor([1.0, 2.0, 3.0, 40.0])
    valid = torch.tensor([[True, True, True, False]])
    ade, fde = displacement_errors(location, future, valid)
    assert torch.allclose(ade, torch.tensor([[2.0]])) and torch.allclose(fde, torch.tensor([[3.0]]))


def test_winner_criterion_and_mode_target_pick_the_right_mode():
    # mode 0 is exact until a 3 m miss at the endpoint (ADE 0.6, FDE 3); mode 1 is 1 m off throughout
    # (ADE 1, FDE 1): the ADE winner is mode 0, the endpoint winner mode 1
    future = torch.cumsum(torch.ones(3, 5, 2), dim=1)
    offset = torch.zeros(3, 2, 5, 2)
    offset[:, 0, -1, 1] = 3.0
    offset[:, 1, :, 1] = 1.0
    logits = torch.tensor([[1.0, -1.0]]).expand(3, 2)
    output = ModelOutput(
        location=(future[:, None] + offset).requires_grad_(), scale=torch.ones(3, 2, 5, 2), logits=logits
    )
    valid = torch.ones(3, 5, dtype=torch.bool)
    log_p = torch.tensor([1.0, -1.0]) - math.log(math.exp(1.0) + math.exp(-1.0))
    for criterion, winner, mean_error, errors in (("endpoint", 1, 1.0, [3.0, 1.0]), ("ade", 0, 0.6, [0.6, 1.0])):
        hard = trajectory_loss(output, future, valid, criterion, "hard")
        # Laplace NLL with unit scale: 2 log 2 + |error| per step, summed over x and y, averaged over steps
        assert math.isclose(hard["regression"].item(), 2 * math.log(2.0) + mean_error, rel_tol=1e-6), criterion
        assert math.isclose(hard["classification"].item(), -log_p[winner].item(), rel_tol=1e-6), criterion
        assert math.isclose(
            hard["loss"].item(), hard["regression"].item() + hard["classification"].item(), rel_tol=1e-6
        )
        soft = trajectory_loss(output, future, valid, criterion, "soft")["classification"]
        target = torch.softmax(-torch.tensor(errors), 0)  # HiVT's soft target: softmax of the negative error
        assert math.isclose(soft.item(), -(target * log_p).sum().item(), rel_tol=1e-6), criterion


def test_agents_without_future_are_ignored():
    future = torch.zeros(2, 4, 2)
    output = two_mode_output(future, (1.0, 3.0))
    valid = torch.tensor([[True] * 4, [False] * 4])
    with_empty = trajectory_loss(output, future, valid, "endpoint", "soft")["loss"]
    alone = trajectory_loss(two_mode_output(future[:1], (1.0, 3.0)), future[:1], valid[:1], "endpoint", "soft")
    assert torch.isclose(with_empty, alone["loss"])
    none = trajectory_loss(output, future, torch.zeros_like(valid), "endpoint", "soft")["loss"]
    none.backward()  # an empty batch still has a graph
    assert none.item() == 0.0


def test_accuracy_sums_follow_the_min_fde_convention():
    future = torch.zeros(2, 3, 2)
    location = torch.zeros(2, 2, 3, 2)
    location[:, 0, :, 0] = torch.tensor([0.0, 0.0, 3.0])  # ADE 1, FDE 3: the smaller ADE
    location[:, 1, :, 0] = torch.tensor([2.5, 2.5, 2.5])  # ADE 2.5, FDE 2.5: best by FDE
    valid = torch.ones(2, 3, dtype=torch.bool)
    sums = accuracy_sums(location, future, valid, torch.tensor([True, False]), miss_threshold=2.0)
    assert torch.allclose(sums, torch.tensor([2.5, 2.5, 1.0, 1.0]))
