"""DoRA / LoRA / IA3 from scratch (section III-C, table III): formulas, gradients, merging, in float64
where precision matters; DoRA against the figures of HuggingFace peft's own DoRA."""
from __future__ import annotations

import copy
import json
from pathlib import Path

import pytest
import torch
from torch import nn

from t2f_lite.perception import peft
from t2f_lite.perception.peft import (
    DoRALinear,
    IA3Linear,
    LoRALinear,
    inject_adapters,
    merge,
    trainable_parameters,
    unmerge,
)

ADAPTERS = (DoRALinear, LoRALinear, IA3Linear)
PEFT_REFERENCE = Path(__file__).parent / "data" / "peft_dora_reference.json"


def _linear(i=6, o=5, bias=True, dtype=torch.float64, seed=0):
    torch.manual_seed(seed)
    return nn.Linear(i, o, bias=bias).to(dtype)


def _perturb(layer: nn.Module, seed=1, scale=0.5):
    """Move the adapter away from its initialisation (B != 0, m != ||W||, l != 1)."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in layer.adapter_parameters().values():
            p.add_(scale * torch.randn(p.shape, generator=g, dtype=p.dtype))
    return layer


def _make(kind, base, r=3, alpha=5.0):
    return IA3Linear(base) if kind == "ia3" else {"dora": DoRALinear, "lora": LoRALinear}[kind](
        base, r=r, alpha=alpha)


class Attention(nn.Module):
    def __init__(self, d=8):
        super().__init__()
        self.q_proj, self.k_proj = nn.Linear(d, d), nn.Linear(d, d)
        self.v_proj, self.out_proj = nn.Linear(d, d), nn.Linear(d, d)
        self.norm = nn.LayerNorm(d)

    def forward(self, x):                                   # x (B, T, D)
        q, k, v = self.q_proj(x), self.k_proj(x), self.v_proj(x)
        att = torch.softmax(q @ k.transpose(-1, -2) / q.shape[-1] ** 0.5, dim=-1)
        return self.norm(x + self.out_proj(att @ v))


class Tiny(nn.Module):
    def __init__(self, d=8, layers=2):
        super().__init__()
        self.embed = nn.Linear(3, d)
        self.layers = nn.ModuleList(Attention(d) for _ in range(layers))
        self.head = nn.Linear(d, 1)

    def forward(self, x):
        h = self.embed(x)
        for layer in self.layers:
            h = layer(h)
        return self.head(h)


def _tiny(seed=0):
    torch.manual_seed(seed)
    return Tiny().double()


# --- DoRA: the must-shows --------------------------------------------------------------

def test_dora_parameters_shapes_and_init():
    base = _linear(6, 5)
    d = DoRALinear(base, r=3, alpha=6.0)
    assert isinstance(d.lora_A, nn.Parameter) and d.lora_A.shape == (3, 6)
    assert isinstance(d.lora_B, nn.Parameter) and d.lora_B.shape == (5, 3)
    assert isinstance(d.magnitude, nn.Parameter) and d.magnitude.shape == (5,)
    assert d.scaling == pytest.approx(2.0)
    assert torch.all(d.lora_B == 0) and d.lora_A.abs().sum() > 0
    # row norms: one per output feature, the norm over the input dimension
    torch.testing.assert_close(d.magnitude.detach(), base.weight.detach().norm(dim=1))
    assert not base.weight.requires_grad and not base.bias.requires_grad
    assert d.lora_A.requires_grad and d.lora_B.requires_grad and d.magnitude.requires_grad


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_dora_equals_base_at_init(dtype):
    base = _linear(16, 12, dtype=dtype)
    d = DoRALinear(base, r=4, alpha=8.0)
    x = torch.randn(3, 7, 16, dtype=dtype)                  # (B, T, D)
    err = (d(x) - base(x)).abs().max().item()
    assert err <= 1e-6, err


def test_dora_equals_peft():
    """DoRALinear against HuggingFace peft's own DoRA (LoraConfig(use_dora=True), figures recorded by
    tests/data/peft_dora_reference.py; peft is not installed here): from the same float64 weights, the
    initial magnitude, the output, the gradients of lora_A, lora_B and the magnitude (with peft's
    detached norm), and the merged weight all agree to 1e-9, with and without a bias."""
    ref = json.loads(PEFT_REFERENCE.read_text())
    T = lambda v: torch.tensor(v, dtype=torch.float64)        # noqa: E731
    gaps = {}
    for case in ref["cases"]:
        W = T(case["W"])
        base = nn.Linear(W.shape[1], W.shape[0], bias=case["bias"]).double()
        with torch.no_grad():
            base.weight.copy_(W)
            if case["bias"]:
                base.bias.copy_(T(case["b"]))
        layer = DoRALinear(base, r=ref["r"], alpha=ref["alpha"])
        gap = {"magnitude at init": layer.magnitude - T(case["magnitude_init"])}
        with torch.no_grad():
            for name in ("lora_A", "lora_B", "magnitude"):
                getattr(layer, name).copy_(T(case[name]))
        y = layer(T(case["x"]))
        (y * T(case["grad_out"])).sum().backward()
        gap["output"] = y - T(case["y"])
        for name in ("lora_A", "lora_B", "magnitude"):
            gap[f"gradient of {name}"] = getattr(layer, name).grad - T(case[f"grad_{name}"])
        gap["merged weight"] = merge(layer).weight - T(case["merged_W"])
        for what, d in gap.items():
            gaps[what] = max(gaps.get(what, 0.0), d.abs().max().item())
    worst = max(gaps.values())
    print(f"DoRALinear vs peft {ref['peft']} DoRA: max |difference| {worst:.1e} ({gaps})")
    assert worst <= 1e-9, gaps


@pytest.mark.parametrize("kind", ["dora", "lora", "ia3"])
@pytest.mark.parametrize("bias", [True, False])
def test_merged_equals_unmerged_float64(kind, bias):
    base = _linear(7, 5, bias=bias)
    w0 = base.weight.detach().clone()
    b0 = base.bias.detach().clone() if bias else None
    layer = _perturb(_make(kind, base))
    x = torch.randn(4, 7, dtype=torch.float64)
    y_unmerged = layer(x)
    assert (y_unmerged - nn.functional.linear(x, w0, base.bias)).abs().max() > 1e-3  # adapter acts
    lin = merge(layer)
    assert type(lin) is nn.Linear
    err = (lin(x) - y_unmerged).abs().max().item()
    assert err <= 1e-5, err
    assert (layer(x) - y_unmerged).abs().max().item() <= 1e-5       # merged wrapper runs the merge
    unmerge(layer)
    assert torch.equal(base.weight, w0) and (not bias or torch.equal(base.bias, b0))   # restored exactly
    assert torch.equal(layer(x), y_unmerged)


def test_dora_merged_weight_is_magnitude_times_unit_direction():
    layer = _perturb(DoRALinear(_linear(7, 5), r=2, alpha=3.0))
    w = peft.dora_merged_weight(layer.base.weight, layer.lora_A, layer.lora_B, layer.magnitude,
                                layer.scaling)
    # each output feature's row has norm |m| and the direction of V = W + s B A
    torch.testing.assert_close(w.norm(dim=1), layer.magnitude.detach().abs())
    v = layer.base.weight + layer.scaling * layer.lora_B @ layer.lora_A
    cos = nn.functional.cosine_similarity(w, v, dim=1) * layer.magnitude.sign()
    torch.testing.assert_close(cos, torch.ones(5, dtype=torch.float64))


def test_gradcheck_float64_dora():
    """DoRA's backward treats ||V|| as a constant (section 4.3), so finite differences through the
    layer itself would see the norm move with A and B. Check (1) the layer's gradient in x and m
    (which ||V|| does not depend on) and (2) the gradient in all of x, A, B, m with ||V|| held at
    a fixed value: both are then exact derivatives of the forward, and gradcheck must pass."""
    layer = _perturb(DoRALinear(_linear(5, 4), r=2, alpha=3.0))
    W, b, s = layer.base.weight, layer.base.bias, layer.scaling
    A, B = layer.lora_A.detach(), layer.lora_B.detach()
    x = torch.randn(3, 5, dtype=torch.float64, requires_grad=True)
    m = layer.magnitude.detach().clone().requires_grad_(True)

    def f_layer(x, m):
        return torch.func.functional_call(layer, {"magnitude": m}, (x,))

    assert torch.autograd.gradcheck(f_layer, (x, m), eps=1e-6, atol=1e-6)
    n0 = peft.dora_weight_norm(W, A, B, s)

    def f_fixed_norm(x, A, B, m):
        return peft.dora_forward(x, W, b, A, B, m, s, weight_norm=n0)

    args = (x, A.clone().requires_grad_(True), B.clone().requires_grad_(True), m)
    assert torch.autograd.gradcheck(f_fixed_norm, args, eps=1e-6, atol=1e-6)
    torch.testing.assert_close(f_fixed_norm(*args), layer(x))       # same forward as the layer


@pytest.mark.parametrize("kind", ["lora", "ia3"])
def test_gradcheck_float64(kind):
    layer = _perturb(_make(kind, _linear(5, 4), r=2, alpha=3.0))
    names = list(layer.adapter_parameters())
    x = torch.randn(3, 5, dtype=torch.float64, requires_grad=True)

    def f(x, *params):
        return torch.func.functional_call(layer, dict(zip(names, params)), (x,))

    params = tuple(p.detach().clone().requires_grad_(True) for p in layer.adapter_parameters().values())
    assert torch.autograd.gradcheck(f, (x, *params), eps=1e-6, atol=1e-5)


def test_dora_norm_is_detached():
    """Gradients equal a manual computation in which ||V|| is a constant (DoRA section 4.3),
    and differ from the gradient through the norm (so the test can tell the two apart)."""
    layer = _perturb(DoRALinear(_linear(6, 4), r=2, alpha=4.0))
    x = torch.randn(5, 6, dtype=torch.float64)
    g_out = torch.randn(5, 4, dtype=torch.float64)
    (layer(x) * g_out).sum().backward()
    got = {n: p.grad.clone() for n, p in layer.adapter_parameters().items()}

    W, b, s = layer.base.weight.detach(), layer.base.bias.detach(), layer.scaling

    def manual(detach: bool):
        A = layer.lora_A.detach().clone().requires_grad_(True)
        B = layer.lora_B.detach().clone().requires_grad_(True)
        m = layer.magnitude.detach().clone().requires_grad_(True)
        V = W + s * B @ A
        n = V.norm(dim=1)
        if detach:
            n = n.detach()
        y = x @ (m.unsqueeze(1) * V / n.unsqueeze(1)).T + b
        (y * g_out).sum().backward()
        return {"lora_A": A.grad, "lora_B": B.grad, "magnitude": m.grad}

    want = manual(detach=True)
    for name in want:
        torch.testing.assert_close(got[name], want[name], atol=1e-10, rtol=1e-10)
    through = manual(detach=False)
    assert (through["lora_A"] - got["lora_A"]).abs().max() > 1e-6


def test_alpha_is_used():
    for cls in (DoRALinear, LoRALinear):
        outs = []
        for alpha in (2.0, 8.0):
            layer = _perturb(cls(_linear(6, 4), r=2, alpha=alpha))   # same seeds: same A, B, m
            assert layer.scaling == pytest.approx(alpha / 2)
            outs.append(layer(torch.ones(1, 6, dtype=torch.float64)))
        assert (outs[0] - outs[1]).abs().max() > 1e-3, cls.__name__


def test_lora_and_ia3_formulas():
    base = _linear(6, 4)
    lo = _perturb(LoRALinear(copy.deepcopy(base), r=2, alpha=6.0))
    x = torch.randn(3, 6, dtype=torch.float64)
    torch.testing.assert_close(lo(x), base(x) + 3.0 * x @ lo.lora_A.T @ lo.lora_B.T)
    ia = IA3Linear(copy.deepcopy(base))
    torch.testing.assert_close(ia(x), base(x))                       # l = 1 at init
    _perturb(ia)
    torch.testing.assert_close(ia(x), ia.ia3_l * base(x))


def test_bad_input_errors():
    base = _linear()
    for bad_r in (0, -1, 2.5, True, "4", None):
        for cls in (DoRALinear, LoRALinear):
            with pytest.raises(ValueError, match="r \\(the rank\\) must be a positive int"):
                cls(base, r=bad_r)
    for bad_alpha in (0, -1.0, float("nan"), float("inf"), None):
        with pytest.raises(ValueError, match="alpha"):
            LoRALinear(base, alpha=bad_alpha)
    for cls in (DoRALinear, LoRALinear, IA3Linear):
        with pytest.raises(ValueError, match="nn.Linear"):
            cls(nn.Conv2d(1, 1, 1))
        with pytest.raises(ValueError, match="already an adapter"):
            cls(DoRALinear(_linear()))
    assert base.weight.requires_grad and base.bias.requires_grad     # a refused build changed nothing
    for cls in ADAPTERS:            # no check per forward pass: torch refuses a wrong width or dtype
        with pytest.raises(RuntimeError):
            cls(_linear())(torch.zeros(2, 5, dtype=torch.float64))
        with pytest.raises(RuntimeError):
            cls(_linear())(torch.zeros(2, 6, dtype=torch.float32))
    with pytest.raises(ValueError, match="kind"):
        inject_adapters(_tiny(), kind="qlora")
    with pytest.raises(ValueError, match="no submodule named"):
        inject_adapters(_tiny(), kind="dora", targets=("query",))
    model = _tiny()
    with pytest.raises(ValueError, match=r"layers\.0\.norm is a LayerNorm, adapters wrap nn\.Linear only"):
        inject_adapters(model, kind="lora", targets=("q_proj", "norm"))
    assert not any(isinstance(m, ADAPTERS) for m in model.modules())    # refused before any change
    with pytest.raises(ValueError, match="merge"):
        merge(_linear())
    layer = DoRALinear(_linear())
    merge(layer)
    with pytest.raises(ValueError, match="already merged"):
        merge(layer)


def test_zero_weight_row_gives_no_nan():
    base = _linear(4, 3)
    with torch.no_grad():
        base.weight[1] = 0
    d = DoRALinear(base)
    y = d(torch.randn(2, 4, dtype=torch.float64))
    assert torch.isfinite(y).all()
    x = torch.randn(2, 4, dtype=torch.float64)
    torch.testing.assert_close(d(x), base(x))              # the zero row outputs its bias


# --- whole models ------------------------------------------------------------------------------

@pytest.mark.parametrize("kind", ["dora", "lora", "ia3"])
def test_inject_freezes_all_but_adapters(kind):
    model = _tiny()
    x = torch.randn(2, 5, 3, dtype=torch.float64)
    y0 = model(x)
    inject_adapters(model, kind=kind, r=2, alpha=4.0)
    adapters = [(n, m) for n, m in model.named_modules() if isinstance(m, ADAPTERS)]
    assert sorted(n for n, _ in adapters) == ["layers.0.q_proj", "layers.0.v_proj",
                                              "layers.1.q_proj", "layers.1.v_proj"]
    assert all(type(m.k_proj) is nn.Linear and type(m.out_proj) is nn.Linear for m in model.layers)
    trainable = {n for n, p in model.named_parameters() if p.requires_grad}
    want = {f"{a}.{p}" for a, m in adapters for p in m.adapter_parameters()}
    assert trainable == want
    t, total = trainable_parameters(model)
    assert t == sum(p.numel() for a, m in adapters for p in m.adapter_parameters().values())
    assert total == sum(p.numel() for p in model.parameters()) and 0 < t < total
    torch.testing.assert_close(model(x), y0)                         # equal to the base at init
    model(x).sum().backward()                                        # only adapters get gradients
    assert all((p.grad is not None) == (n in want) for n, p in model.named_parameters())


def test_inject_none_full_and_targets():
    model = inject_adapters(_tiny(), kind="none")
    assert trainable_parameters(model)[0] == 0
    model = inject_adapters(_tiny(), kind="full")
    t, total = trainable_parameters(model)
    assert t == total and not any(isinstance(m, ADAPTERS) for m in model.modules())
    model = inject_adapters(_tiny(), kind="dora", targets=("q_proj", "k_proj", "v_proj", "out_proj"))
    assert all(isinstance(getattr(m, n), DoRALinear) for m in model.layers
               for n in ("q_proj", "k_proj", "v_proj", "out_proj"))
    with pytest.raises(ValueError, match="already has adapters"):
        inject_adapters(model, kind="lora")


def test_deterministic():
    """The same seed gives the same injected model, the same training step and the same output; another
    seed gives other adapter weights (so the check is not vacuous)."""
    def run(seed):
        model = inject_adapters(_tiny(), kind="dora", r=2, alpha=4.0)
        torch.manual_seed(seed)
        for m in model.modules():                      # fresh adapter weights from this seed
            if isinstance(m, DoRALinear):
                nn.init.normal_(m.lora_B, std=0.1)
        opt = torch.optim.SGD([p for p in model.parameters() if p.requires_grad], lr=0.1)
        x = torch.randn(3, 5, 3, dtype=torch.float64)          # (B, T, 3)
        model(x).square().mean().backward()
        opt.step()
        return model(x).detach(), {n: p.detach().clone() for n, p in model.named_parameters() if p.requires_grad}

    (ya, sa), (yb, sb), (yc, sc) = run(7), run(7), run(8)
    assert torch.equal(ya, yb) and all(torch.equal(sa[k], sb[k]) for k in sa)
    assert not torch.equal(ya, yc) and any(not torch.equal(sa[k], sc[k]) for k in sa)


@pytest.mark.parametrize("kind", ["dora", "lora", "ia3"])
def test_remove_adapters_gives_back_the_backbone(kind):
    """peft.remove_adapters, the inverse of inject_adapters: every adapter replaced by its frozen base
    nn.Linear (the same object), so the model has the backbone's state dict keys and weights and
    computes the backbone's output, whatever the adapters learned; a merged adapter is refused."""
    backbone = _tiny()
    want = {k: v.clone() for k, v in backbone.state_dict().items()}
    x = torch.randn(2, 5, 3, dtype=torch.float64)
    y0 = backbone(x).detach()
    model = inject_adapters(copy.deepcopy(backbone), kind=kind, r=2, alpha=4.0)
    bases = {n: m.base for n, m in model.named_modules() if isinstance(m, ADAPTERS)}
    assert len(bases) == 4
    for _, m in model.named_modules():
        if isinstance(m, ADAPTERS):
            _perturb(m, seed=5)
    assert (model(x) - y0).abs().max() > 1e-4                          # the adapters act
    assert peft.remove_adapters(model) is model
    assert not any(isinstance(m, ADAPTERS) for m in model.modules())
    assert all(model.get_submodule(n) is b and type(b) is nn.Linear for n, b in bases.items())
    sd = model.state_dict()
    assert sd.keys() == want.keys() and all(torch.equal(sd[k], want[k]) for k in want)
    torch.testing.assert_close(model(x), y0, atol=0, rtol=0)
    fresh = _tiny(seed=3)
    fresh.load_state_dict(sd)                                          # strict: a backbone state dict
    torch.testing.assert_close(fresh(x), y0, atol=0, rtol=0)
    again = inject_adapters(model, kind=kind, r=2, alpha=4.0)          # and adapters can go on again
    torch.testing.assert_close(again(x), y0)
    assert peft.remove_adapters(_tiny()).state_dict().keys() == want.keys()     # no adapters: unchanged


def test_remove_adapters_refuses_a_merged_adapter():
    model = inject_adapters(_tiny(), kind="dora", r=2, alpha=4.0)
    merge(model.layers[1].v_proj)
    with pytest.raises(ValueError, match="remove_adapters: layers.1.v_proj is merged; unmerge it first"):
        peft.remove_adapters(model)
    unmerge(model.layers[1].v_proj)
    peft.remove_adapters(model)
    assert type(model.layers[1].v_proj) is nn.Linear
