"""Widening a trained actor by the reference-root-motion inputs keeps what it does."""

from __future__ import annotations

import pytest
import torch
from rsl_rl.modules import EmpiricalNormalization

from m3imic_train.models import mlp
from m3imic_train.widen import widen_actor_inputs, widen_optimizer_state


def _actor(n_in: int, seed: int = 0) -> dict[str, torch.Tensor]:
    torch.manual_seed(seed)
    norm = EmpiricalNormalization(n_in)
    norm.update(torch.randn(64, n_in) * 3 + 1)
    net = mlp([n_in, 16, 5])
    return {
        **{f"obs_normalizer.{k}": v for k, v in norm.state_dict().items()},
        **{f"mlp.{k}": v for k, v in net.state_dict().items()},
    }


def _act(state: dict, x: torch.Tensor) -> torch.Tensor:
    n_in = state["mlp.0.weight"].shape[1]
    norm, net = EmpiricalNormalization(n_in), mlp([n_in, 16, 5])
    norm.load_state_dict({k[15:]: v for k, v in state.items() if k.startswith("obs_normalizer.")})
    net.load_state_dict({k[4:]: v for k, v in state.items() if k.startswith("mlp.")})
    return net(norm(x))


def test_the_widened_actor_acts_as_before_whatever_the_new_inputs():
    old = _actor(10)
    mean, var = torch.tensor([0.5, -1.0, 0.0]), torch.tensor([4.0, 1.0, 0.25])
    new = widen_actor_inputs(old, 13, mean, var)
    x = torch.randn(32, 10)
    extra = torch.randn(32, 3) * 5
    torch.testing.assert_close(_act(new, torch.cat([x, extra], 1)), _act(old, x))
    assert torch.equal(new["obs_normalizer._mean"][0, 10:], mean)
    assert torch.allclose(new["obs_normalizer._std"][0, 10:], var.sqrt())
    assert new["obs_normalizer.count"] == old["obs_normalizer.count"]


def test_widening_refuses_what_is_not_a_narrower_actor():
    old = _actor(10)
    with pytest.raises(ValueError, match="cannot widen 10 actor inputs to 10"):
        widen_actor_inputs(old, 10, torch.zeros(0), torch.zeros(0))
    with pytest.raises(ValueError, match=r"with \(2,\) new statistics"):
        widen_actor_inputs(old, 13, torch.zeros(2), torch.ones(2))
    with pytest.raises(ValueError, match="not an actor state dict"):
        widen_actor_inputs({"mlp.0.weight": torch.zeros(4, 10)}, 13, torch.zeros(3), torch.ones(3))


def test_the_optimizer_moments_of_the_first_layer_gain_zero_columns():
    w, b = torch.nn.Parameter(torch.randn(4, 6)), torch.nn.Parameter(torch.randn(4))
    opt = torch.optim.Adam([b, w])
    (w.sum() + b.sum()).backward()
    opt.step()
    st = widen_optimizer_state(opt.state_dict(), 1, 6, 9)
    for k in ("exp_avg", "exp_avg_sq"):
        assert st["state"][1][k].shape == (4, 9)
        assert torch.equal(st["state"][1][k][:, :6], opt.state_dict()["state"][1][k])
        assert not st["state"][1][k][:, 6:].any()
        assert torch.equal(st["state"][0][k], opt.state_dict()["state"][0][k])
    # the widened state loads into an optimizer of the wider parameter
    w2 = torch.nn.Parameter(torch.randn(4, 9))
    opt2 = torch.optim.Adam([b, w2])
    opt2.load_state_dict(st)
    (w2.sum() + b.sum()).backward()
    opt2.step()
