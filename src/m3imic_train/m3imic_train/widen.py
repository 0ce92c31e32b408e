"""Warm-starting an actor whose proprioception gained terms (``env.reference_root_motion``).

The new input columns of the actor's first layer start at zero, so the widened actor acts exactly
as the one it came from until PPO finds a use for them; the observation normaliser's new entries
start at the statistics of the training motions, because after ~10^8 samples its running estimate
would barely move from a default of mean 0, variance 1. Resuming a run this way also widens the
optimizer's moments of that layer (zero for the new columns), so everything else continues exactly.
"""

from __future__ import annotations

import torch

NORMALISER = ("obs_normalizer._mean", "obs_normalizer._var", "obs_normalizer._std")
FIRST_LAYER = "mlp.0.weight"


def widen_actor_inputs(
    state: dict[str, torch.Tensor], new_in: int, mean: torch.Tensor, var: torch.Tensor
) -> dict[str, torch.Tensor]:
    """``state`` (an actor state dict) with ``new_in - old_in`` inputs appended (``mean`` / ``var``
    their normaliser statistics); ``ValueError`` if ``state`` is not an actor that narrower."""
    w = state.get(FIRST_LAYER)
    if w is None or any(k not in state for k in NORMALISER):
        raise ValueError(f"not an actor state dict with a normaliser ({FIRST_LAYER} missing)")
    old_in = w.shape[1]
    extra = new_in - old_in
    if extra <= 0 or mean.shape != (extra,) or var.shape != (extra,):
        raise ValueError(
            f"cannot widen {old_in} actor inputs to {new_in} with {tuple(mean.shape)} new statistics"
        )
    out = dict(state)
    out[FIRST_LAYER] = torch.cat([w, w.new_zeros(w.shape[0], extra)], dim=1)
    added = {"_mean": mean, "_var": var, "_std": var.sqrt()}
    for key in NORMALISER:
        old = state[key]
        new = added[key.rsplit(".", 1)[1]].to(old.dtype).reshape(1, extra)
        out[key] = torch.cat([old, new], dim=1)
    return out


def widen_optimizer_state(opt_state: dict, param_index: int, old_in: int, new_in: int) -> dict:
    """A torch optimizer ``state_dict`` whose per-parameter tensors of parameter ``param_index``
    (the actor's first layer) gain ``new_in - old_in`` zero columns (Adam's moments)."""
    state = {**opt_state["state"]}
    entry = state.get(param_index)
    if entry is not None:
        widened = {}
        for k, v in entry.items():
            if torch.is_tensor(v) and v.ndim == 2 and v.shape[1] == old_in:
                v = torch.cat([v, v.new_zeros(v.shape[0], new_in - old_in)], dim=1)
            widened[k] = v
        state[param_index] = widened
    return {**opt_state, "state": state}
