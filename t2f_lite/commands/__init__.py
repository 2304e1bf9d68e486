"""The command line `python -m t2f_lite <command>`: one thin module per command, each calling the
library (the library never imports this package).

Files:
    main.py              the dispatcher and its usage text
    common.py            what commands share: --help text from a docstring, planner-backend options
    demo.py              `demo "COMMAND"`: the whole system (algorithm 1), writes the episode folder
    fold.py              `fold`: one fold, before and after
    plan.py              `plan "COMMAND"`: the task planner alone (section III-B)
    eval_planner.py      `eval-planner`: table IV in miniature
    evaluate.py          `evaluate`: the benchmark protocol (section IV-B, table I)
    dataset.py           `dataset`: expert demonstrations
    dagger.py            `dagger`: the expert's labels on the model's own states (section III-E, DAgger)
    pretrain.py          `pretrain`: SigLIP-lite from scratch (section III-C)
    train.py             `train`: the perception module (section III-E)
    recipe.py            `recipe NAME`: a checkpoint from nothing, then its evaluation (III-E, IV)
    ablate.py            `ablate`: tables II and III in miniature (section IV-E)
    bench.py             `bench NAME`: a benchmark of t2f_lite/bench/
    grade.py             `grade EXERCISE_DIR`: grade a student's exercise (t2f_lite/grading.py)
    render_notebooks.py  `render-notebooks`: the executed copies of the notebooks in docs/notebooks/

Entry points:
    main(argv) in main.py (what `python -m t2f_lite` runs); each command's main(argv)
"""
