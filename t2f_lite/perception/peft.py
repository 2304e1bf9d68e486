"""Parameter-efficient fine-tuning from scratch: DoRA, with LoRA and IA3 for the ablation.

Paper section III-C: the SigLIP2 backbone is frozen and "we apply DoRA to the query and value
matrices" of its attention layers; table III compares PEFT none / LoRA / IA3 / DoRA / full fine-tuning.

DoRA (Liu et al., ICML 2024) splits a weight W (out x in) into a magnitude and a direction:

    W = m * W / ||W||            (eq. 2; m = ||W|| per output feature)
    W' = m * V / ||V||,  V = W + s * B @ A,   s = alpha / r            (eq. 5, LoRA on the direction)

where ||.|| is the norm of each output feature's weight vector: the norm over `in` for every row of
the (out x in) torch weight. The paper writes W as (in x out) and calls it a column norm; HuggingFace
peft and this module compute `V.norm(dim=1)`, the same thing. ||V|| is detached from the graph
(section 4.3): it is treated as a constant in backward, which saves memory and barely changes the
gradient. With A Kaiming-uniform, B zeros and m = ||W||, the wrapped layer equals its base at
initialisation. The forward never builds W' explicitly (peft's formulation):

    y = W x + (m / ||V|| - 1) * (W x) + (m / ||V||) * s * B (A x) + b

which is algebraically (m / ||V||) * V x + b, i.e. the merged layer.

Shapes: x is (..., in) (e.g. (B, T, D) tokens), W is (out, in), A is (r, in), B is (out, r),
m and l are (out,).

The module imports only torch (it sits upstream of encoder.py and model.py).
"""
from __future__ import annotations

import math
import os
from typing import Iterable

import torch
import torch.nn.functional as F
from torch import nn

from t2f_lite.io import load_torch, save_torch

KINDS = ("none", "lora", "ia3", "dora", "full")
ADAPTER_FORMAT = "t2f_lite.adapters/1"
# guards m / ||V|| against a row of V that is exactly zero (0 / 0 would be NaN)
_NORM_EPS = 1e-12


# ---------------------------------------------------------------------------------------------
# plain functions (the exercise ex03_dora reimplements these three)
# ---------------------------------------------------------------------------------------------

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


# ---------------------------------------------------------------------------------------------
# the three adapter layers
# ---------------------------------------------------------------------------------------------

def _check_base(base: object, who: str) -> nn.Linear:
    if isinstance(base, _AdapterBase):
        raise ValueError(f"{who}: base is already an adapter ({type(base).__name__}); "
                         "wrap the plain nn.Linear instead")
    if not isinstance(base, nn.Linear):
        raise ValueError(f"{who}: base must be a torch.nn.Linear, got {type(base).__name__}")
    return base


def _check_r_alpha(r: object, alpha: object, who: str) -> tuple[int, float]:
    if isinstance(r, bool) or not isinstance(r, int) or r < 1:
        raise ValueError(f"{who}: r (the rank) must be a positive int, got {r!r}")
    if isinstance(alpha, bool) or not isinstance(alpha, (int, float)) or not math.isfinite(alpha) \
            or alpha <= 0:
        raise ValueError(f"{who}: alpha must be a finite number > 0 (scaling = alpha / r), "
                         f"got {alpha!r}")
    return int(r), float(alpha)


def _autocast_on(x: torch.Tensor) -> bool:
    """Autocast active for x's device (torch >= 2.4 takes the device type; older: no argument)."""
    try:
        return torch.is_autocast_enabled(x.device.type)
    except TypeError:
        return torch.is_autocast_enabled()


class _AdapterBase(nn.Module):
    """Shared plumbing: a frozen `base` nn.Linear, an input check, merge state."""

    kind = "?"

    def __init__(self, base: nn.Linear) -> None:
        super().__init__()
        self.base = base
        for p in self.base.parameters():
            p.requires_grad_(False)
        self.in_features = base.in_features
        self.out_features = base.out_features
        self.merged = False

    def _check_input(self, x: torch.Tensor) -> None:
        if not isinstance(x, torch.Tensor) or x.dim() == 0 or x.shape[-1] != self.in_features:
            shape = tuple(x.shape) if isinstance(x, torch.Tensor) else type(x).__name__
            raise ValueError(f"{type(self).__name__}: expected input (..., {self.in_features}), "
                             f"got {shape}")
        dtype = self.base.weight.dtype
        if x.dtype != dtype and not _autocast_on(x):
            raise ValueError(f"{type(self).__name__}: the input has dtype {x.dtype} but the layer has dtype "
                             f"{dtype}; they must match: convert the input (x.to({dtype})) or the layer "
                             f"(layer.to({x.dtype}), e.g. .double())")

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        self._check_input(x)
        if self.merged:            # the adapter lives inside base.weight now
            return self.base(x)
        return self._adapted(x)

    def adapter_parameters(self) -> dict[str, nn.Parameter]:
        """The adapter's own parameters by name (what adapter_state_dict saves)."""
        return {n: p for n, p in self.named_parameters(recurse=False)}

    def _adapted(self, x: torch.Tensor) -> torch.Tensor:  # pragma: no cover - abstract
        raise NotImplementedError

    def _merged_weight_bias(self) -> tuple[torch.Tensor, torch.Tensor | None]:  # pragma: no cover
        raise NotImplementedError

    def _unmerged_weight_bias(self) -> tuple[torch.Tensor, torch.Tensor | None]:  # pragma: no cover
        raise NotImplementedError


class DoRALinear(_AdapterBase):
    """DoRA on one nn.Linear (DoRA eq. 5; paper section III-C applies it to query and value).

    Parameters: `lora_A` (r, in) Kaiming-uniform, `lora_B` (out, r) zeros, `magnitude` (out,) set to
    the row norms ||W|| (norm over `in` per output feature), `scaling` = alpha / r. The base weight
    and bias are frozen. Input (..., in) -> output (..., out); at initialisation the output equals
    `base(x)`. No dropout, so merged and unmerged outputs agree exactly (a known peft pitfall).
    """

    kind = "dora"

    def __init__(self, base: nn.Linear, r: int = 4, alpha: float = 8.0) -> None:
        base = _check_base(base, "DoRALinear")
        r, alpha = _check_r_alpha(r, alpha, "DoRALinear")
        super().__init__(base)
        self.r, self.alpha, self.scaling = r, alpha, alpha / r
        w = base.weight
        kw = dict(dtype=w.dtype, device=w.device)
        self.lora_A = nn.Parameter(torch.empty(r, base.in_features, **kw))
        nn.init.kaiming_uniform_(self.lora_A, a=math.sqrt(5))   # peft's (and nn.Linear's) init
        self.lora_B = nn.Parameter(torch.zeros(base.out_features, r, **kw))
        # with B = 0, ||W + s B A|| = ||W||: the norm of W + s*B@A per output feature
        self.magnitude = nn.Parameter(dora_init_magnitude(
            w.detach() + self.scaling * (self.lora_B.detach() @ self.lora_A.detach())))
        # ||V|| at merge time, needed to undo m / ||V|| exactly (peft caches it the same way)
        self.register_buffer("_merge_norm", None, persistent=False)

    def _adapted(self, x: torch.Tensor) -> torch.Tensor:
        return dora_forward(x, self.base.weight, self.base.bias, self.lora_A, self.lora_B,
                            self.magnitude, self.scaling)

    def _merged_weight_bias(self):
        w = self.base.weight
        self._merge_norm = dora_weight_norm(w, self.lora_A, self.lora_B, self.scaling)
        return (dora_merged_weight(w, self.lora_A, self.lora_B, self.magnitude, self.scaling),
                self.base.bias)

    def _unmerged_weight_bias(self):
        # W' = (m / n) V  =>  V = W' n / m  =>  W = V - s B A
        if bool((self.magnitude == 0).any()):
            raise ValueError("DoRALinear.unmerge: some magnitudes are 0, the merge cannot be undone")
        v = self.base.weight * (self._merge_norm / self.magnitude).unsqueeze(1)
        self._merge_norm = None
        return v - self.scaling * (self.lora_B @ self.lora_A), self.base.bias

    def extra_repr(self) -> str:
        return f"in={self.in_features}, out={self.out_features}, r={self.r}, alpha={self.alpha}"


class LoRALinear(_AdapterBase):
    """LoRA on one nn.Linear (Hu et al. 2021): y = W x + s * B(A x) + b, s = alpha / r.

    `lora_A` (r, in) Kaiming-uniform, `lora_B` (out, r) zeros, so it equals its base at
    initialisation. Input (..., in) -> output (..., out). The PEFT "LoRA" row of table III.
    """

    kind = "lora"

    def __init__(self, base: nn.Linear, r: int = 4, alpha: float = 8.0) -> None:
        base = _check_base(base, "LoRALinear")
        r, alpha = _check_r_alpha(r, alpha, "LoRALinear")
        super().__init__(base)
        self.r, self.alpha, self.scaling = r, alpha, alpha / r
        kw = dict(dtype=base.weight.dtype, device=base.weight.device)
        self.lora_A = nn.Parameter(torch.empty(r, base.in_features, **kw))
        nn.init.kaiming_uniform_(self.lora_A, a=math.sqrt(5))
        self.lora_B = nn.Parameter(torch.zeros(base.out_features, r, **kw))

    def _adapted(self, x: torch.Tensor) -> torch.Tensor:
        return self.base(x) + self.scaling * F.linear(F.linear(x, self.lora_A), self.lora_B)

    def _merged_weight_bias(self):
        return self.base.weight + self.scaling * (self.lora_B @ self.lora_A), self.base.bias

    def _unmerged_weight_bias(self):
        return self.base.weight - self.scaling * (self.lora_B @ self.lora_A), self.base.bias

    def extra_repr(self) -> str:
        return f"in={self.in_features}, out={self.out_features}, r={self.r}, alpha={self.alpha}"


class IA3Linear(_AdapterBase):
    """IA3 on one nn.Linear (Liu et al. 2022): y = l * (W x + b), l (out,) initialised to ones.

    Bias handling: the whole base output, bias included, is rescaled (as peft does for attention
    projections), so the merge is exact: W' = diag(l) W, b' = l * b. The parameter is `ia3_l`
    (peft's name). Input (..., in) -> output (..., out). The PEFT "IA3" row of table III.
    """

    kind = "ia3"

    def __init__(self, base: nn.Linear) -> None:
        base = _check_base(base, "IA3Linear")
        super().__init__(base)
        self.ia3_l = nn.Parameter(torch.ones(base.out_features, dtype=base.weight.dtype,
                                             device=base.weight.device))

    def _adapted(self, x: torch.Tensor) -> torch.Tensor:
        return self.ia3_l * self.base(x)

    def _merged_weight_bias(self):
        b = self.base.bias
        return self.ia3_l.unsqueeze(1) * self.base.weight, None if b is None else self.ia3_l * b

    def _unmerged_weight_bias(self):
        if bool((self.ia3_l == 0).any()):
            raise ValueError("IA3Linear.unmerge: some entries of ia3_l are 0, the merge cannot be "
                             "undone (division by zero)")
        b = self.base.bias
        return self.base.weight / self.ia3_l.unsqueeze(1), None if b is None else b / self.ia3_l

    def extra_repr(self) -> str:
        return f"in={self.in_features}, out={self.out_features}"


ADAPTER_TYPES = (DoRALinear, LoRALinear, IA3Linear)


def _check_adapter(layer: object, who: str) -> _AdapterBase:
    if not isinstance(layer, _AdapterBase):
        raise ValueError(f"{who}: expected a DoRALinear, LoRALinear or IA3Linear, "
                         f"got {type(layer).__name__}")
    return layer


@torch.no_grad()
def merge(layer: _AdapterBase) -> nn.Linear:
    """Fold the adapter into the base weight (DoRA: W' = m V / ||V||) and return the base nn.Linear.

    In place, as peft's merge: afterwards `layer(x)` runs the plain merged linear (the adapter
    parameters are kept but unused until `unmerge(layer)`), and the returned nn.Linear (the same
    object as `layer.base`, frozen) can be used on its own, e.g. for inference. Do not train or
    edit the adapter parameters while merged: unmerge recomputes the update from them.
    """
    layer = _check_adapter(layer, "merge")
    if layer.merged:
        raise ValueError("merge: this layer is already merged; call unmerge(layer) first")
    w, b = layer._merged_weight_bias()
    layer.base.weight.copy_(w)
    if b is not None:
        layer.base.bias.copy_(b)
    layer.merged = True
    return layer.base


@torch.no_grad()
def unmerge(layer: _AdapterBase) -> _AdapterBase:
    """Undo `merge`: restore the original base weights (up to rounding) and the adapter forward."""
    layer = _check_adapter(layer, "unmerge")
    if not layer.merged:
        raise ValueError("unmerge: this layer is not merged")
    w, b = layer._unmerged_weight_bias()
    layer.base.weight.copy_(w)
    if b is not None:
        layer.base.bias.copy_(b)
    layer.merged = False
    return layer


# ---------------------------------------------------------------------------------------------
# whole models
# ---------------------------------------------------------------------------------------------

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
    if isinstance(targets, str):
        targets = (targets,)
    targets = tuple(targets)
    if not targets or not all(isinstance(t, str) and t for t in targets):
        raise ValueError(f"inject_adapters: targets must be non-empty attribute names, got {targets!r}")
    if kind in ("lora", "dora"):
        _check_r_alpha(r, alpha, f"inject_adapters(kind={kind!r})")
    if any(isinstance(m, _AdapterBase) for m in model.modules()):
        raise ValueError("inject_adapters: the model already has adapters; build a fresh model")
    if kind == "full":
        for p in model.parameters():
            p.requires_grad_(True)
        return model
    for p in model.parameters():
        p.requires_grad_(False)
    if kind == "none":
        return model

    found = []
    for parent_name, parent in list(model.named_modules()):
        for child_name, child in list(parent.named_children()):
            if child_name not in targets:
                continue
            full = f"{parent_name}.{child_name}" if parent_name else child_name
            if not isinstance(child, nn.Linear):
                raise ValueError(f"inject_adapters: {full} is a {type(child).__name__}, adapters "
                                 "wrap nn.Linear only")
            adapter = IA3Linear(child) if kind == "ia3" else \
                (DoRALinear if kind == "dora" else LoRALinear)(child, r=r, alpha=alpha)
            setattr(parent, child_name, adapter)
            found.append(full)
    if not found:
        linears = sorted({n.rsplit(".", 1)[-1] for n, m in model.named_modules()
                          if isinstance(m, nn.Linear)})
        raise ValueError(f"inject_adapters: no submodule named any of {targets} in the model; "
                         f"nn.Linear names present: {linears}")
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
    trainable = total = 0
    for p in model.parameters():
        total += p.numel()
        if p.requires_grad:
            trainable += p.numel()
    return trainable, total


def _adapters(model: nn.Module) -> list[tuple[str, _AdapterBase]]:
    return [(n, m) for n, m in model.named_modules() if isinstance(m, _AdapterBase)]


def adapter_state_dict(model: nn.Module) -> dict[str, torch.Tensor]:
    """The adapter weights alone: {"<module path>.<lora_A|lora_B|magnitude|ia3_l>": tensor}.

    Base weights are not included (they are the frozen backbone). Empty for kinds "none"/"full".
    """
    sd = {}
    for name, layer in _adapters(model):
        if layer.merged:
            raise ValueError(f"adapter_state_dict: {name} is merged; unmerge it first")
        for pname, p in layer.adapter_parameters().items():
            sd[f"{name}.{pname}" if name else pname] = p.detach().clone()
    return sd


def load_adapter_state_dict(model: nn.Module, sd: dict) -> nn.Module:
    """Copy adapter weights from `sd` (see adapter_state_dict) into `model`'s adapters, checking
    that the keys match exactly and every shape agrees; raises ValueError naming what differs."""
    if not isinstance(sd, dict):
        raise ValueError(f"load_adapter_state_dict: expected a dict of tensors, got {type(sd).__name__}")
    own = {}
    for name, layer in _adapters(model):
        if layer.merged:
            raise ValueError(f"load_adapter_state_dict: {name} is merged; unmerge it first")
        for pname, p in layer.adapter_parameters().items():
            own[f"{name}.{pname}" if name else pname] = p
    if not own:
        raise ValueError("load_adapter_state_dict: the model has no adapters; call "
                         "inject_adapters(model, kind=...) with the kind the file was saved with")
    missing = sorted(set(own) - set(sd))
    unexpected = sorted(set(sd) - set(own))
    if missing or unexpected:
        raise ValueError("load_adapter_state_dict: keys do not match the model's adapters "
                         f"(missing {len(missing)}: {missing[:4]}, unexpected {len(unexpected)}: "
                         f"{unexpected[:4]}); was it saved from another adapter kind or model?")
    for key, p in own.items():
        t = sd[key]
        if not isinstance(t, torch.Tensor):
            raise ValueError(f"load_adapter_state_dict: {key} is a {type(t).__name__}, not a tensor")
        if tuple(t.shape) != tuple(p.shape):
            raise ValueError(f"load_adapter_state_dict: {key} has shape {tuple(t.shape)}, the model "
                             f"expects {tuple(p.shape)} (a different r or layer size?)")
        if not torch.isfinite(t).all():
            raise ValueError(f"load_adapter_state_dict: {key} contains NaN or inf")
    with torch.no_grad():
        for key, p in own.items():
            p.copy_(sd[key].to(dtype=p.dtype, device=p.device))
    return model


def _adapter_config(model: nn.Module) -> dict:
    layers = _adapters(model)
    kinds = sorted({m.kind for _, m in layers})
    cfg = {"kind": kinds[0] if len(kinds) == 1 else ",".join(kinds)}
    rs = sorted({getattr(m, "r", 0) for _, m in layers})
    alphas = sorted({getattr(m, "alpha", 0.0) for _, m in layers})
    cfg["r"] = rs[0] if len(rs) == 1 else rs
    cfg["alpha"] = alphas[0] if len(alphas) == 1 else alphas
    return cfg


def save_adapters(model: nn.Module, path: str | os.PathLike) -> None:
    """Write the adapter weights alone (atomically) with their kind, r and alpha."""
    sd = adapter_state_dict(model)
    if not sd:
        raise ValueError("save_adapters: the model has no adapters (kind 'none' or 'full'); "
                         "save model.state_dict() with t2f_lite.io.save_torch instead")
    save_torch(path, {"format": ADAPTER_FORMAT, **_adapter_config(model), "state": sd})


def load_adapters(model: nn.Module, path: str | os.PathLike) -> nn.Module:
    """Load a file written by save_adapters into a model with matching adapters (weights_only).

    Raises FileNotFoundError for a missing file and ValueError for a damaged file, a file of
    another format, or a kind / r / alpha / key / shape that does not match the model.
    """
    obj = load_torch(path)
    if not isinstance(obj, dict) or obj.get("format") != ADAPTER_FORMAT or "state" not in obj:
        raise ValueError(f"load_adapters: {path} is not a t2f_lite adapter file "
                         f"(expected format {ADAPTER_FORMAT!r})")
    own = _adapter_config(model) if _adapters(model) else None
    if own is None:
        raise ValueError(f"load_adapters: the model has no adapters; call inject_adapters(model, "
                         f"kind={obj.get('kind')!r}, r={obj.get('r')!r}, alpha={obj.get('alpha')!r}) first")
    for key in ("kind", "r", "alpha"):
        if obj.get(key) != own[key]:
            raise ValueError(f"load_adapters: {path} was saved with {key}={obj.get(key)!r}, the "
                             f"model's adapters have {key}={own[key]!r}")
    return load_adapter_state_dict(model, obj["state"])
