"""Training the perception module (paper section III-E, eq. 14; SigLIP-lite pretraining of III-C).

Files:
    pretrain.py     SigLIP-lite pretrained with the sigmoid loss on simulator image-text pairs
    captions.py     the pretraining captions: seen-wording descriptions of garments and their parts
    train.py        the training loop: frozen SigLIP-lite + adapters + fusion + decoders, Adam, the
                    training configuration (TRAIN_DEFAULTS), the held-out loss and the loss curve
    step.py         one training step: the batch (instructions, targets) and its loss
    losses.py       eq. 14's heatmap BCE, and the grounding losses of the stated addition
    demos.py        expert demonstrations loaded into memory (folders, or records made on the fly)
    dagger.py       DAgger's data: the expert's pixels on the states the model's own folds leave
    diagnostics.py  pixel errors of a model's action pixels and grounding peaks on demonstrations
    options.py      what every training run shares: option checks, progress bar, denormal flush
    recipes.py      every command that makes a checkpoint from nothing, then its evaluation

Entry points:
    train.run(demos, out, train_config, model_config) (or `python -m t2f_lite train`),
    step.step_loss(model, batch, cfg), pretrain.run(demos, out)
    (or `python -m t2f_lite pretrain`), demos_from_records(records),
    heatmap_loss(logit_pick, logit_place, gt_pick, gt_place), recipes.run_recipe(name)
    (or `python -m t2f_lite recipe quick|benchmark|full`), dagger.generate(checkpoint, out_dir, n)
    (or `python -m t2f_lite dagger`)
"""
