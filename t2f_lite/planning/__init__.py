"""The task planning module M_T (paper section III-B, algorithm 1 line 2, table IV).

Files:
    planner.py  plan(command): prompt -> backend -> answer parsed and checked into sub-tasks
    prompt.py   what a language model is told: scene, ICIL examples, the chain-of-thought answer format
    rules.py    the offline backend: rules compose a command's folds (count words, task names, stated
                defaults) and answer in the prompt's format
    layout.py   where the named parts lie as a plan folds them (the simulator's fold): which parts it stacks
    grammar.py  the words of a folding command: parts, directions, connectives (shared with the ASR)
    llm.py      the backend for any OpenAI-compatible chat-completions server (llama.cpp, Ollama, vLLM)

Entry points:
    plan(command, scene=None, backend=None) -> Plan (a list of sub-tasks; .notes: the choices made
    where the command left one open, "folding from left to right"), build_prompt(command, scene),
    parse_plan(text, garment), rule_based (the offline backend), http_backend(base_url, model)
"""
