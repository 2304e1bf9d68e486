"""Training the perception module (paper section III-E, eq. 14; SigLIP-lite pretraining of III-C).

Files:
    pretrain.py     SigLIP-lite pretrained with the sigmoid loss on simulator image-text pairs
    captions.py     the pretraining captions: seen-wording descriptions of garments and their parts
    train.py        frozen SigLIP-lite + adapters + fusion + decoders, Adam, the heatmap loss of eq. 14
    losses.py       eq. 14's heatmap BCE, and the grounding losses of the stated addition
    demos.py        expert demonstrations loaded into memory (folders, or records made on the fly)
    diagnostics.py  pixel errors of a model's action pixels and grounding peaks on demonstrations
    options.py      what every training run shares: option checks, progress bar, denormal flush
    recipes.py      every command that makes a checkpoint from nothing, then its evaluation

Entry points:
    train.run(demos, out, config) (or `python -m t2f_lite train`), pretrain.run(demos, out)
    (or `python -m t2f_lite pretrain`), demos_from_records(records),
    heatmap_loss(logit_pick, logit_place, gt_pick, gt_place), recipes.run_recipe(name)
    (or `python -m t2f_lite recipe quick|benchmark|full`)
"""
