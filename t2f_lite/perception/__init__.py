"""The visual perception module M_V (paper section III-C, figure 3, eqs. 1-12).

Files:
    segment.py    garment box, mask and workspace crop (the Grounding DINO + SAM step, in OpenCV)
    encoder.py    SigLIP-lite: the small dual encoder standing in for the frozen SigLIP2 (eq. 1)
    peft.py       DoRA, and LoRA and IA3 for the ablation, written from scratch
    fusion.py     bidirectional cross-attention fusion (eqs. 2-8), and table II's transformer fusion
    grounding.py  phrase grounding maps from the backbone (a stated addition)
    decoder.py    the CUN heatmap decoders and the action pixel (eqs. 9-12)
    model.py      the module assembled, checkpoints by name (benchmark, full), the policy `predict`

Entry points:
    segment.segment(rgb, depth) -> {"mask", "box", "workspace", "rgb", "depth", "area_px"},
    load_model(checkpoint), predict(model, rgb, depth, instruction) -> pick and place pixels and
    heatmaps, DoRALinear(base, r, alpha), inject_adapters(model, kind), trainable_parameters(model)
"""
