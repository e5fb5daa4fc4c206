import pytest
import torch

from hybrid.rl.config import EnvConfig, PolicyConfig
from hybrid.rl.env import observation_space
from hybrid.rl.policy import policy_kwargs


def _extractor(name: str, context: str):
    kwargs = policy_kwargs(PolicyConfig(name=name, context=context))
    torch.manual_seed(0)
    return kwargs["features_extractor_class"](observation_space(EnvConfig()), **kwargs["features_extractor_kwargs"])


def _observation(agents_value: float) -> dict[str, torch.Tensor]:
    space = observation_space(EnvConfig())
    torch.manual_seed(1)
    observation = {key: torch.randn(3, *box.shape) for key, box in space.spaces.items()}
    observation["lanes_mask"] = torch.ones_like(observation["lanes_mask"])
    observation["agents_mask"] = torch.ones_like(observation["agents_mask"])
    observation["agents"] = torch.full_like(observation["agents"], agents_value)
    return observation


@pytest.mark.parametrize("name", ["transformer", "mlp"])
def test_the_papers_context_reads_the_lanes_only_and_ours_reads_the_agents_too(name):
    with torch.no_grad():
        lanes = _extractor(name, "lanes")
        assert torch.equal(lanes(_observation(0.0)), lanes(_observation(5.0)))
        both = _extractor(name, "lanes_agents")
        assert not torch.allclose(both(_observation(0.0)), both(_observation(5.0)))
