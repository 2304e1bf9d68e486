"""The whole system: algorithm 1 and figure 1 of the paper (speech -> plan -> perception -> UR5),
section III-A.

Files:
    pipeline.py       algorithm 1: ASR, planner, segmentation, perception, pixel to 3D, UR5, cloth
    episode_files.py  the episode folder of a run: PNG strip, WebM video, meshcat HTML, URScript, JSON
    asr.py            speech recognition f_asr (algorithm 1 line 1), offline: readings ranked by one
                      score, a confidence, asking or stopping when unsure
    spoken.py         the planner's words for the recogniser, built from the planner's lexicon

Entry points:
    asr.hear(wav_path, garment=None, yes=False, ask=None) -> Heard (its .command, .readings, .confidence),
    run(command, seed=0, garment=None, speech=None) -> Episode (or `python -m t2f_lite demo "..."`),
    transcribe(wav_path), episode_files.write_episode(ep, out_dir)
"""
