"""Tasks, instruction language, expert demonstrations and the evaluation protocol
(paper sections IV-B tasks and metrics, III-E data, eq. 13).

Files:
    tasks.py     the five folding tasks (DSF, DTF, FCIF, TSF, TF) and the expert (oracle) that runs them
    language.py  sub-task templates, part synonyms, seen / unseen wording, the tokenizer, commands
    dataset.py   expert demonstrations D = {zeta_i} written as shards; Gaussian heatmap targets
    protocol.py  the SI / UI / UT evaluation protocol: episodes, success, MPD, MIoU, table I layout

Entry points:
    TASKS, run_oracle(task, cloth, seed) -> states, language.instruction(pick, place, garment),
    split_instruction(text), dataset.generate(out_dir, n) (or `python -m t2f_lite dataset`),
    dataset.gaussian_heatmap(uv, size), evaluate(policy, episodes) (or `python -m t2f_lite evaluate`)
"""
