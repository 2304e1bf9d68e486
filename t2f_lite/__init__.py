"""t2f_lite: Talk2Fold in miniature, for teaching (see README.md for the map of the paper).

The public plain functions are imported lazily, so `import t2f_lite` stays fast and a notebook pays
only for the components it uses.
"""
from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

# public name -> module that defines it
_EXPORTS = {
    # cloth world (section IV-A: the stand-in for SoftGym)
    "make_garment": "cloth", "GARMENT_KINDS": "garments", "keypoint_names": "garments",
    "Cloth": "cloth", "pick_place": "cloth", "particle_positions": "cloth", "settle": "cloth",
    "copy_cloth": "cloth", "keypoint_xy": "cloth",
    "render": "rendering", "cloth_mask": "rendering", "intrinsics": "camera",
    "camera_to_world": "camera",
    "mpd": "metrics", "mask_iou": "metrics", "is_success": "metrics", "reflect": "metrics",
    "fold_target": "metrics",
    "SUCCESS_MPD_M": "metrics",
    # tasks, language, data, protocol (section IV)
    "TASKS": "tasks", "run_oracle": "tasks",
    "split_instruction": "language", "instruction": "language", "parse_instruction": "language",
    "DemoDataset": "dataset", "gaussian_heatmap": "dataset",
    "evaluate": "protocol",
    # perception module (section III-C)
    "DoRALinear": "peft", "LoRALinear": "peft", "IA3Linear": "peft", "inject_adapters": "peft",
    "trainable_parameters": "peft", "adapter_state_dict": "peft",
    "load_adapter_state_dict": "peft", "save_adapters": "peft", "load_adapters": "peft",
    "predict": "model", "load_model": "model",
    # planner (section III-B)
    "plan": "planner", "build_prompt": "planner", "PlanError": "planner", "parse_plan": "planner",
    "http_backend": "llm",
    # robot (section III-D)
    "fk": "robot", "jacobian": "robot", "ik": "robot", "UnreachableError": "robot",
    "pixel_to_camera": "pixel_to_3d", "pixel_to_world": "pixel_to_3d", "pixel_to_base": "pixel_to_3d",
    "base_to_world": "pixel_to_3d", "calibrate_handeye": "pixel_to_3d",
    "pick_place_trajectory": "primitives", "to_urscript": "urscript",
    # system (algorithm 1)
    "run": "pipeline", "transcribe": "asr",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 't2f_lite' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"t2f_lite.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(list(globals()) + __all__)
