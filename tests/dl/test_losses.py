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


def test_winner_is_the_closest_mode_and_hard_target_matches_it():
    future = torch.cumsum(torch.ones(3, 5, 2), dim=1)
    output = two_mode_output(future, (2.0, 0.0))
    valid = torch.ones(3, 5, dtype=torch.bool)
    for criterion in ("endpoint", "ade"):
        losses = trajectory_loss(output, future, valid, criterion, "hard")
        # best mode 1 has zero error: NLL = 2 log 2 per step, CE of uniform logits = log 2
        assert torch.isclose(losses["regression"], 2 * torch.log(torch.tensor(2.0)))
        assert torch.isclose(losses["classification"], torch.log(torch.tensor(2.0)))
    soft = trajectory_loss(output, future, valid, "endpoint", "soft")["classification"]
    expected = -(torch.softmax(torch.tensor([-2.0, 0.0]), 0) * torch.log(torch.tensor([0.5, 0.5]))).sum()
    assert torch.isclose(soft, expected)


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
