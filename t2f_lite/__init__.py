"""t2f_lite: Talk2Fold in miniature, for teaching (see README.md for the map of the paper).

The public plain functions are imported lazily, so `import t2f_lite` stays fast and a notebook pays
only for the components it uses. Importing the package first sets the CPU thread policy (cpu.py:
OpenMP's waiting threads sleep instead of spinning), which must happen before torch is imported.
"""
from __future__ import annotations

import importlib
from typing import Any

from t2f_lite.cpu import apply_thread_policy

apply_thread_policy()       # before torch loads OpenMP: waiting threads sleep, not spin (cpu.py)

__version__ = "0.1.0"

# the public names, by the module of t2f_lite that defines them
_MODULES = {
    # the cloth world (section IV-A: the stand-in for SoftGym)
    "sim.garments": ("GARMENT_KINDS", "keypoint_names"),
    "sim.cloth": ("Cloth", "make_garment", "pick_place", "particle_positions", "settle", "copy_cloth",
                  "keypoint_xy"),
    "sim.rendering": ("render", "cloth_mask"),
    "sim.camera": ("intrinsics", "camera_to_world"),
    "sim.metrics": ("mpd", "mask_iou", "is_success", "reflect", "fold_target", "SUCCESS_MPD_M"),
    # tasks, language, data, protocol (sections IV-B, III-E)
    "data.tasks": ("TASKS", "run_oracle"),
    "data.language": ("split_instruction", "instruction", "parse_instruction"),
    "data.dataset": ("gaussian_heatmap",),
    "data.protocol": ("evaluate",),
    # the perception module (section III-C)
    "perception.peft": ("DoRALinear", "LoRALinear", "IA3Linear", "inject_adapters", "trainable_parameters"),
    "perception.model": ("predict", "load_model"),
    # the task planner (section III-B)
    "planning.planner": ("plan", "build_prompt", "PlanError", "parse_plan"),
    "planning.llm": ("http_backend",),
    # the robot (section III-D)
    "robot.ur5": ("fk", "jacobian", "ik", "UnreachableError"),
    "robot.pixel_to_3d": ("pixel_to_camera", "pixel_to_world", "pixel_to_base", "base_to_world"),
    "robot.handeye": ("calibrate_handeye",),
    "robot.primitives": ("pick_place_trajectory",),
    "robot.urscript": ("to_urscript",),
    # the system (algorithm 1)
    "system.pipeline": ("run",),
    "system.asr": ("transcribe",),
}
_EXPORTS = {name: module for module, names in _MODULES.items() for name in names}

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
