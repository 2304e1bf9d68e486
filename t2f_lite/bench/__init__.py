"""The benchmarks: each prints its measured figures as one JSON line (`python -m t2f_lite bench NAME`);
the README's table of figures comes from them.

Files:
    sim.py      the cloth world (section IV-A): folds against the analytic reflection, speed, a fuzz
    dataset.py  expert demonstrations per second on two workers, memory
    model.py    perception inference time and size of both checkpoints, DoRA's trainable share (III-C)
    pixels.py   pixel errors of a checkpoint and its grounding maps on SI and UT demonstrations, or on
                the open split's episodes against the expert on the model's own state (--split open)
    robot.py    FK / Jacobian accuracy, IK, pixel round trip, hand-eye, reachability (III-D, V-A)
    demo.py     the main command end to end (algorithm 1) over seeds
    asr.py      the recogniser on commands spoken by espeak-ng voices: heard, chosen, same plan (III-A)
    train.py    where a training step's time goes: data, encoder, decoders, losses, backward, optimiser (III-E)

Entry points:
    run(fast) in each module, called by `python -m t2f_lite bench sim|dataset|model|pixels|robot|demo|asr|train`
"""
