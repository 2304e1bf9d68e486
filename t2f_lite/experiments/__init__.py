"""Experiments that go beyond one run: the ablations of tables II and III (paper section IV-E) and
the planner's success of table IV (section III-B), graded in simulation.

Files:
    ablate.py             the ablations in miniature: one training run per cell, pixel tables
    planner_eval.py       planning success per task, seen / unseen / open, every plan verified in sim
    open_commands.jsonl   the 100 open commands with their intended plans (data, not code)
    everyday_commands.jsonl  short everyday commands with the plans a person means, or refusals (data)

Entry points:
    ablate.ablate(demos, episodes, seed, workdir, cells)
    (or `python -m t2f_lite ablate`), planner_eval.evaluate_planner(backend)
    (or `python -m t2f_lite eval-planner`)
"""
