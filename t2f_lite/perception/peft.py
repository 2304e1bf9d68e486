"""Parameter-efficient fine-tuning from scratch: DoRA, with LoRA and IA3 for the ablation.

Paper section III-C: the SigLIP2 backbone is frozen and "we apply DoRA to the query and value
matrices" of its attention layers; table III compares PEFT none / LoRA / IA3 / DoRA / full fine-tuning.

DoRA (Liu et al., ICML 2024) splits a weight W (out x in) into a magnitude and a direction:

    W = m * W / ||W||            (eq. 2; m = ||W|| per output feature)
    W' = m * V / ||V||,  V = W + s * B @ A,   s = alpha / r            (eq. 5, LoRA on the direction)

where ||.|| is the norm of each output feature's weight vector: the norm over `in` for every row of
the (out x in) torch weight. The paper writes W as (in x out) and calls it a column norm; HuggingFace
peft and this module compute `V.norm(dim=1)`, the same thing. ||V|| is detached from the graph
(section 4.3): it is treated as a constant in backward, which saves memory; the gradients of A and B
are then not the exact ones (notebook 04 measures how far), and DoRA reports no loss of accuracy from
it. With A Kaiming-uniform, B zeros and m = ||W||, the wrapped layer equals its base at initialisation. The forward never builds W' explicitly (peft's formulation):

    y = W x + (m / ||V|| - 1) * (W x) + (m / ||V||) * s * B (A x) + b

which is algebraically (m / ||V||) * V x + b, i.e. the merged layer.

Shapes: x is (..., in) (e.g. (B, T, D) tokens), W is (out, in), A is (r, in), B is (out, r),
m and l are (out,).

Arguments are checked once, when a layer is built or adapters are injected; the forward pass trusts
its input (torch itself refuses a wrong last dimension or dtype). The module imports torch and the
standard library only (it sits upstream of encoder.py and model.py).
"""
from __future__ import annotations

import math
from typing import Iterable

import torch
import torch.nn.functional as F
from torch import nn

KINDS = ("none", "lora", "ia3", "dora", "full")
# guards m / ||V|| against a row of V that is exactly zero (0 / 0 would be NaN)
_NORM_EPS = 1e-12


# --- plain functions (the exercise ex03_dora reimplements three of them) -----------------------

def dora_init_magnitude(weight: torch.Tensor) -> torch.Tensor:
    """DoRA eq. 2: the magnitude m = ||W|| of each output feature; weight (out, in) -> (out,)."""
    return torch.linalg.vector_norm(weight.detach(), dim=1).clone()


def dora_weight_norm(weight: torch.Tensor, lora_A: torch.Tensor, lora_B: torch.Tensor,
                     scaling: float) -> torch.Tensor:
    """||V|| = ||W + s * B @ A|| per output feature, DETACHED (DoRA section 4.3); -> (out,)."""
    with torch.no_grad():
        v = weight + scaling * (lora_B @ lora_A)
        return torch.linalg.vector_norm(v, dim=1).clamp_min(_NORM_EPS)


def dora_forward(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor | None,
                 lora_A: torch.Tensor, lora_B: torch.Tensor, magnitude: torch.Tensor,
                 scaling: float, weight_norm: torch.Tensor | None = None) -> torch.Tensor:
    """DoRA eq. 5 as a forward pass, without building W':

    y = W x + (m/||V|| - 1) * (W x) + (m/||V||) * s * B(A x) + b,   V = W + s * B @ A,

    with ||V|| (out,) detached (section 4.3). x (..., in), weight (out, in), bias (out,) or None,
    lora_A (r, in), lora_B (out, r), magnitude (out,) -> y (..., out). `weight_norm` (out,), if
    given, is used as ||V|| instead (a constant; the tests use it to gradcheck the backward).
    """
    # DoRA section 4.3: "we suggest treating ||V + dV||_c in Eq. (5) as a constant, thereby
    # detaching it from the gradient graph" (dora_weight_norm computes it under no_grad)
    norm = dora_weight_norm(weight, lora_A, lora_B, scaling) if weight_norm is None \
        else weight_norm.detach()                                       # (out,), constant in backward
    scale = magnitude / norm                                            # (out,)
    wx = F.linear(x, weight)                                            # (..., out)
    lora = F.linear(F.linear(x, lora_A), lora_B)                        # (..., out)
    y = wx + (scale - 1.0) * wx + scale * (scaling * lora)
    if bias is not None:
        y = y + bias
    return y


def dora_merged_weight(weight: torch.Tensor, lora_A: torch.Tensor, lora_B: torch.Tensor,
                       magnitude: torch.Tensor, scaling: float) -> torch.Tensor:
    """DoRA eq. 5 merged: W' = m * V / ||V||, V = W + s * B @ A; -> (out, in). The bias is unchanged."""
    v = weight + scaling * (lora_B @ lora_A)
    norm = torch.linalg.vector_norm(v, dim=1).clamp_min(_NORM_EPS)
    return (magnitude / norm).unsqueeze(1) * v


# --- the three adapter layers, on one base -----------------------------------------------------

def _check_r_alpha(r: object, alpha: object, who: str) -> tuple[int, float]:
    if isinstance(r, bool) or not isinstance(r, int) or r < 1:
        raise ValueError(f"{who}: r (the rank) must be a positive int, got {r!r}")
    if isinstance(alpha, bool) or not isinstance(alpha, (int, float)) or not math.isfinite(alpha) \
            or alpha <= 0:
        raise ValueError(f"{who}: alpha must be a finite number > 0 (scaling = alpha / r), "
                         f"got {alpha!r}")
    return int(r), float(alpha)


class _Adapter(nn.Module):
    """A frozen `base` nn.Linear and trainable adapter parameters beside it (the checks run here).

    With `low_rank` (LoRA, DoRA; not IA3) it holds the low-rank pair of rank r: `lora_A` (r, in)
    Kaiming-uniform (peft's and nn.Linear's init), `lora_B` (out, r) zeros, `scaling` s = alpha / r,
    so s * B @ A is 0 at initialisation. A subclass defines `_adapted(x)` (its forward pass) and
    `merged_weight_bias()` (the weight and bias that compute the same as one nn.Linear).
    """

    kind, low_rank = "?", True

    def __init__(self, base: nn.Linear, r: int = 4, alpha: float = 8.0) -> None:
        who = type(self).__name__
        if isinstance(base, _Adapter):
            raise ValueError(f"{who}: base is already an adapter ({type(base).__name__}); "
                             "wrap the plain nn.Linear instead")
        if not isinstance(base, nn.Linear):
            raise ValueError(f"{who}: base must be a torch.nn.Linear, got {type(base).__name__}")
        if self.low_rank:
            r, alpha = _check_r_alpha(r, alpha, who)
        super().__init__()
        self.base = base.requires_grad_(False)
        self.in_features, self.out_features = base.in_features, base.out_features
        self.merged = False
        if self.low_rank:
            self.r, self.alpha, self.scaling = r, alpha, alpha / r
            kw = dict(dtype=base.weight.dtype, device=base.weight.device)
            self.lora_A = nn.Parameter(torch.empty(self.r, self.in_features, **kw))
            nn.init.kaiming_uniform_(self.lora_A, a=math.sqrt(5))
            self.lora_B = nn.Parameter(torch.zeros(self.out_features, self.r, **kw))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x (..., in) -> (..., out): the adapted layer, or the plain base once merged."""
        return self.base(x) if self.merged else self._adapted(x)

    def adapter_parameters(self) -> dict[str, nn.Parameter]:
        """The adapter's own (trainable) parameters by name, the base's excluded."""
        return dict(self.named_parameters(recurse=False))

    def extra_repr(self) -> str:
        rank = f", r={self.r}, alpha={self.alpha}" if self.low_rank else ""
        return f"in={self.in_features}, out={self.out_features}{rank}"


class DoRALinear(_Adapter):
    """DoRA on one nn.Linear (DoRA eq. 5; paper section III-C applies it to query and value).

    Parameters: `lora_A` (r, in), `lora_B` (out, r) as LoRA's, and `magnitude` (out,) set to the row
    norms ||W|| (norm over `in` per output feature). Input (..., in) -> output (..., out); at
    initialisation the output equals `base(x)`. No dropout, so merged and unmerged outputs agree
    exactly (a known peft pitfall).
    """

    kind = "dora"

    def __init__(self, base: nn.Linear, r: int = 4, alpha: float = 8.0) -> None:
        super().__init__(base, r, alpha)
        # with B = 0, V = W: the magnitude starts at ||W|| (eq. 2)
        self.magnitude = nn.Parameter(dora_init_magnitude(base.weight))

    def _adapted(self, x: torch.Tensor) -> torch.Tensor:
        return dora_forward(x, self.base.weight, self.base.bias, self.lora_A, self.lora_B,
                            self.magnitude, self.scaling)

    def merged_weight_bias(self) -> tuple[torch.Tensor, torch.Tensor | None]:
        """W' = m V / ||V|| (eq. 5); the bias is unchanged."""
        return (dora_merged_weight(self.base.weight, self.lora_A, self.lora_B, self.magnitude,
                                   self.scaling), self.base.bias)


class LoRALinear(_Adapter):
    """LoRA on one nn.Linear (Hu et al. 2021): y = W x + s * B(A x) + b, s = alpha / r.

    Equals its base at initialisation (B = 0). Input (..., in) -> output (..., out). The PEFT "LoRA"
    row of table III.
    """

    kind = "lora"

    def _adapted(self, x: torch.Tensor) -> torch.Tensor:
        return self.base(x) + self.scaling * F.linear(F.linear(x, self.lora_A), self.lora_B)

    def merged_weight_bias(self) -> tuple[torch.Tensor, torch.Tensor | None]:
        """W' = W + s B A; the bias is unchanged."""
        return self.base.weight + self.scaling * (self.lora_B @ self.lora_A), self.base.bias


class IA3Linear(_Adapter):
    """IA3 on one nn.Linear (Liu et al. 2022): y = l * (W x + b), l (out,) initialised to ones.

    Bias handling: the whole base output, bias included, is rescaled (as peft does for attention
    projections), so the merge is exact: W' = diag(l) W, b' = l * b. The parameter is `ia3_l`
    (peft's name). Input (..., in) -> output (..., out). The PEFT "IA3" row of table III.
    """

    kind, low_rank = "ia3", False

    def __init__(self, base: nn.Linear) -> None:
        super().__init__(base)
        self.ia3_l = nn.Parameter(torch.ones(self.out_features, dtype=base.weight.dtype,
                                             device=base.weight.device))

    def _adapted(self, x: torch.Tensor) -> torch.Tensor:
        return self.ia3_l * self.base(x)

    def merged_weight_bias(self) -> tuple[torch.Tensor, torch.Tensor | None]:
        """W' = diag(l) W, b' = l * b."""
        b = self.base.bias
        return self.ia3_l.unsqueeze(1) * self.base.weight, None if b is None else self.ia3_l * b


def _check_adapter(layer: object, who: str) -> _Adapter:
    if not isinstance(layer, _Adapter):
        raise ValueError(f"{who}: expected a DoRALinear, LoRALinear or IA3Linear, "
                         f"got {type(layer).__name__}")
    return layer


@torch.no_grad()
def merge(layer: _Adapter) -> nn.Linear:
    """Fold the adapter into the base weight (DoRA: W' = m V / ||V||) and return the base nn.Linear.

    In place, as peft's merge: afterwards `layer(x)` runs the plain merged linear (the adapter
    parameters are kept but unused until `unmerge(layer)`), and the returned nn.Linear (the same
    object as `layer.base`, frozen) can be used on its own, e.g. for inference. The original base
    weight and bias are kept beside it (a copy), so that unmerge restores them exactly.
    """
    layer = _check_adapter(layer, "merge")
    if layer.merged:
        raise ValueError("merge: this layer is already merged; call unmerge(layer) first")
    w, b = layer.merged_weight_bias()
    layer.register_buffer("_unmerged_weight", layer.base.weight.detach().clone(), persistent=False)
    layer.register_buffer("_unmerged_bias", None if b is None else layer.base.bias.detach().clone(),
                          persistent=False)
    layer.base.weight.copy_(w)
    if b is not None:
        layer.base.bias.copy_(b)
    layer.merged = True
    return layer.base


@torch.no_grad()
def unmerge(layer: _Adapter) -> _Adapter:
    """Undo `merge`: restore the base weights as they were before it, and the adapter forward."""
    layer = _check_adapter(layer, "unmerge")
    if not layer.merged:
        raise ValueError("unmerge: this layer is not merged")
    layer.base.weight.copy_(layer._unmerged_weight)
    if layer._unmerged_bias is not None:
        layer.base.bias.copy_(layer._unmerged_bias)
    del layer._unmerged_weight, layer._unmerged_bias
    layer.merged = False
    return layer


# --- whole models ------------------------------------------------------------------------------

def inject_adapters(model: nn.Module, kind: str = "dora", r: int = 4, alpha: float = 8.0,
                    targets: Iterable[str] = ("q_proj", "v_proj")) -> nn.Module:
    """Paper section III-C: "we apply DoRA to the query and value matrices"; table III's PEFT choice.

    Every submodule whose attribute name is in `targets` (default the query and value projections
    `q_proj`, `v_proj` of every attention layer) must be an nn.Linear and is replaced, in place, by
    the adapter of `kind`; all other parameters are frozen. kind "none" freezes everything, "full"
    makes everything trainable (full fine-tuning, no adapter). Returns `model`.
    """
    if kind not in KINDS:
        raise ValueError(f"inject_adapters: kind must be one of {KINDS}, got {kind!r}")
    targets = (targets,) if isinstance(targets, str) else tuple(targets)
    if not targets or not all(isinstance(t, str) and t for t in targets):
        raise ValueError(f"inject_adapters: targets must be non-empty attribute names, got {targets!r}")
    if kind in ("lora", "dora"):
        _check_r_alpha(r, alpha, f"inject_adapters(kind={kind!r})")
    if _adapters(model):
        raise ValueError("inject_adapters: the model already has adapters; build a fresh model")
    if kind in ("none", "full"):
        return model.requires_grad_(kind == "full")

    found = [(f"{path}.{name}" if path else name, parent, name, child)
             for path, parent in model.named_modules() for name, child in parent.named_children()
             if name in targets]
    if not found:
        linears = sorted({n.rsplit(".", 1)[-1] for n, m in model.named_modules()
                          if isinstance(m, nn.Linear)})
        raise ValueError(f"inject_adapters: no submodule named any of {targets} in the model; "
                         f"nn.Linear names present: {linears}")
    for full, _, _, child in found:
        if not isinstance(child, nn.Linear):
            raise ValueError(f"inject_adapters: {full} is a {type(child).__name__}, adapters "
                             "wrap nn.Linear only")
    model.requires_grad_(False)
    for _, parent, name, child in found:
        adapter = IA3Linear(child) if kind == "ia3" else \
            (DoRALinear if kind == "dora" else LoRALinear)(child, r=r, alpha=alpha)
        setattr(parent, name, adapter)
    return model


def remove_adapters(model: nn.Module) -> nn.Module:
    """The inverse of inject_adapters on an unmerged model: every adapter is replaced, in place, by
    its frozen base nn.Linear, so the model is the backbone it was built from (its state dict has
    the keys the backbone had). Returns `model`; a merged adapter raises a ValueError (its base
    weight holds the merged update)."""
    for name, layer in _adapters(model):
        if layer.merged:
            raise ValueError(f"remove_adapters: {name} is merged; unmerge it first")
        parent_name, _, child_name = name.rpartition(".")
        setattr(model.get_submodule(parent_name) if parent_name else model, child_name, layer.base)
    return model


def trainable_parameters(model: nn.Module) -> tuple[int, int]:
    """(trainable, total) parameter counts (shared parameters counted once)."""
    params = list(model.parameters())
    return sum(p.numel() for p in params if p.requires_grad), sum(p.numel() for p in params)


def _adapters(model: nn.Module) -> list[tuple[str, _Adapter]]:
    return [(n, m) for n, m in model.named_modules() if isinstance(m, _Adapter)]
