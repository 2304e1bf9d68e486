"""Writes tests/data/peft_dora_reference.json: HuggingFace peft's own DoRA (LoraConfig(use_dora=True))
on one float64 nn.Linear, the figures tests/test_peft.py holds t2f_lite's DoRALinear to.

Needs peft, which t2f_lite does not install (it runs once, by hand, in an environment that has it):
    python tests/data/peft_dora_reference.py
Records the base weight and bias, peft's initial magnitude, then, with the adapter moved away from its
initialisation, the adapter weights, an input x (N, in), peft's output y (N, out), the gradients of
sum(y * g) in lora_A, lora_B and the magnitude, and the merged weight of merge_and_unload().
"""
import json
from pathlib import Path

import peft
import torch
from peft import LoraConfig, get_peft_model
from torch import nn

IN, OUT, R, ALPHA, N = 7, 5, 3, 5.0, 4


class One(nn.Module):
    def __init__(self, bias: bool):
        super().__init__()
        self.q_proj = nn.Linear(IN, OUT, bias=bias)

    def forward(self, x):
        return self.q_proj(x)


def case(bias: bool, seed: int) -> dict:
    torch.manual_seed(seed)
    model = One(bias).double()
    W = model.q_proj.weight.detach().clone()
    b = model.q_proj.bias.detach().clone() if bias else None
    model = get_peft_model(model, LoraConfig(r=R, lora_alpha=ALPHA, lora_dropout=0.0, use_dora=True,
                                             target_modules=["q_proj"]))
    layer = model.base_model.model.q_proj
    A, B = layer.lora_A["default"].weight, layer.lora_B["default"].weight
    m = layer.lora_magnitude_vector["default"].weight
    m_init = m.detach().clone()
    g = torch.Generator().manual_seed(seed + 100)
    with torch.no_grad():                         # away from the initialisation (B = 0, m = ||W||)
        for p in (A, B, m):
            p.add_(0.5 * torch.randn(p.shape, generator=g, dtype=p.dtype))
    x = torch.randn(N, IN, generator=g, dtype=torch.float64)
    grad_out = torch.randn(N, OUT, generator=g, dtype=torch.float64)
    y = model(x)
    (y * grad_out).sum().backward()
    out = {"bias": bias, "W": W, "b": b, "magnitude_init": m_init, "lora_A": A.detach().clone(),
           "lora_B": B.detach().clone(), "magnitude": m.detach().clone(), "x": x, "grad_out": grad_out,
           "y": y.detach(), "grad_lora_A": A.grad, "grad_lora_B": B.grad, "grad_magnitude": m.grad}
    out["merged_W"] = model.merge_and_unload().q_proj.weight.detach().clone()
    return {k: v.tolist() if isinstance(v, torch.Tensor) else v for k, v in out.items()}


if __name__ == "__main__":
    ref = {"peft": peft.__version__, "torch": torch.__version__, "r": R, "alpha": ALPHA,
           "cases": [case(True, 0), case(False, 1)]}
    path = Path(__file__).with_suffix(".json")
    path.write_text(json.dumps(ref, indent=1) + "\n")
    print("wrote", path)
