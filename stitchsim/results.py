"""Result files: atomic JSON writers (never NaN) and the stored insertion result (.npz).

A stored insertion result holds the scenario, the per-step needle poses and forces, the
track and the RK coefficients after every step, so that rendering and the robot checks
can consume a simulation without re-running the physics. Loading rebuilds the
(deterministic) discretisation from the scenario.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from stitchsim.errors import InputError
from stitchsim.files import atomic_write_bytes

__all__ = ["atomic_write_bytes", "check_stored_numbers", "check_writable", "load_result",
           "save_result", "write_json"]

FORMAT_VERSION = 2  # 2: the displacement field and the needle path; no model rebuild


def _check_finite(obj: Any, where: str = "") -> None:
    if isinstance(obj, float) and not math.isfinite(obj):
        raise ValueError(f"non-finite value {obj!r} at {where or '<root>'}")
    if isinstance(obj, dict):
        for k, v in obj.items():
            _check_finite(v, f"{where}.{k}" if where else str(k))
    elif isinstance(obj, list | tuple):
        for i, v in enumerate(obj):
            _check_finite(v, f"{where}[{i}]")


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def write_json(path: str | Path, obj: Any) -> None:
    """Atomic JSON writer that refuses NaN and infinities (ValueError naming the field).

    Args:
        path: the file to write (indented JSON, a final newline).
        obj: JSON-able data; numpy arrays, integers, floats and bools are converted.

    Raises:
        ValueError: a non-finite number (naming its dotted path); nothing is written.
        TypeError: a value JSON cannot hold.
    """
    plain = json.loads(json.dumps(obj, default=_json_default))
    _check_finite(plain)
    atomic_write_bytes(path, (json.dumps(plain, indent=2, allow_nan=False) + "\n").encode())


def check_writable(path: str | Path, what: str = "output") -> Path:
    """InputError unless ``path``'s folder exists and is writable (checked before long work).

    Args:
        path: the output file.
        what: what the file is, in the message ("output", "video", ...).

    Returns:
        ``path`` as a ``Path``.

    Raises:
        InputError: the folder is missing or not writable, or ``path`` is a directory.
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise InputError(f"{path}: {what} folder {folder} does not exist")
    if not os.access(folder, os.W_OK):
        raise InputError(f"{path}: {what} folder {folder} is not writable")
    if path.is_dir():
        raise InputError(f"{path}: {what} is a directory")
    return path


# ------------------------------------------------------------- stored results
def save_result(result, path: str | Path) -> None:
    """Store an InsertionResult as a compressed .npz (atomically): the JSON result, the
    needle path, and the displacement field (particles, kernel dilations, coefficients per
    step), so that loading it does not rebuild the tissue model.

    Args:
        result: the ``InsertionResult`` to store.
        path: the .npz file to write.
    """
    import io

    meta = {
        "format": FORMAT_VERSION,
        "scenario": result.scenario.to_dict(),
        "scenario_source": result.scenario.source,
        "result": result.to_dict(),
        "report": None if result.report is None else result.report.to_dict(),
    }
    field = result.displacement_field
    buffer = io.BytesIO()
    np.savez_compressed(
        buffer,
        meta=np.frombuffer(json.dumps(meta, default=_json_default).encode(), dtype=np.uint8),
        particles=field.particles,
        dilation=field.dilation,
        coefficients=field.coefficients,
        track_reference_mm=result.track_reference_mm,
        track_deformed_mm=result.track_deformed_mm,
    )
    atomic_write_bytes(path, buffer.getvalue())


def load_result(path: str | Path):
    """Read a result stored by ``save_result``, or the chosen plan of a ``plan-stitch
    --json`` file (its ``result_file``, next to it).

    Args:
        path: a .npz written by ``save_result``, or a ``plan-stitch --json`` file.

    Returns:
        The ``InsertionResult``, its scenario validated and its arrays checked.

    Raises:
        InputError: a missing, foreign, damaged or older-format file (naming it).
    """
    import zipfile

    from stitchsim.insertion import DisplacementField
    from stitchsim.scenario import scenario_from_dict

    path = Path(path)
    if path.suffix == ".json":
        path = _result_file_of(path)
    try:
        with np.load(path) as data:
            meta = json.loads(bytes(data["meta"]).decode())
            particles = data["particles"]
            dilation = data["dilation"]
            coefficients = data["coefficients"]
            track_ref = data["track_reference_mm"]
            track_def = data["track_deformed_mm"]
    except FileNotFoundError:
        raise InputError(f"{path}: file not found") from None
    except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        # a truncated file, another array under a name, a meta that is no JSON
        raise InputError(
            f"{path}: not a stitchsim result file ({exc.__class__.__name__})") from None
    if not isinstance(meta, dict):
        raise InputError(f"{path}: not a stitchsim result file (its meta is no JSON object)")
    if meta.get("format") != FORMAT_VERSION:
        raise InputError(f"{path}: result format {meta.get('format')!r} is not supported "
                         f"(expected {FORMAT_VERSION}; re-run the insertion)")
    for key in ("scenario", "result"):
        if not isinstance(meta.get(key), dict):
            raise InputError(f"{path}: damaged result file ({key}: missing or not an object)")
    r = meta["result"]
    check_stored_numbers(path, r, "result")
    check_stored_numbers(path, meta.get("report"), "report")
    try:
        scenario = scenario_from_dict(meta["scenario"], str(meta.get("scenario_source",
                                                                     path)))
    except InputError as exc:
        raise InputError(f"{path}: damaged result file (its scenario: {exc})") from None
    _check_stored_arrays(path, particles, dilation, coefficients, track_ref, track_def,
                         r.get("steps"))
    field = DisplacementField(particles, dilation, coefficients)
    try:
        return _result_from_meta(path, meta, r, scenario, field, track_ref, track_def)
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise InputError(f"{path}: damaged result file ({exc.__class__.__name__}: "
                         f"{exc})") from None


#: The largest magnitude a number of a stored result may have (mm, N, N mm, rad, s): far
#: beyond any insertion's, far below where arithmetic on it overflows.
STORED_NUMBER_MAX = 1e6


def check_stored_numbers(path: str | Path, value: Any, where: str) -> None:
    """InputError naming ``path`` and the field for a non-finite or huge number anywhere in
    the stored JSON ``value``.

    Args:
        path: the file, named in the message.
        value: parsed JSON (dicts, lists, numbers, strings, None); bools pass.
        where: the dotted path of ``value``, named in the message.

    Raises:
        InputError: a number that is not finite or exceeds ``STORED_NUMBER_MAX`` in
            magnitude.
    """
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return
    if isinstance(value, (int, float)):
        if not (math.isfinite(value) and abs(value) <= STORED_NUMBER_MAX):
            raise InputError(f"{path}: damaged result file ({where}: {value!r}, a stored "
                             f"number must be finite and at most {STORED_NUMBER_MAX:g} in "
                             f"magnitude)")
        return
    if isinstance(value, dict):
        for key, item in value.items():
            check_stored_numbers(path, item, f"{where}.{key}")
    elif isinstance(value, list):
        for k, item in enumerate(value):
            check_stored_numbers(path, item, f"{where}[{k}]")


def _check_stored_arrays(path: Path, particles, dilation, coefficients, track_ref,
                         track_def, steps: Any) -> None:
    """InputError naming ``path`` unless the stored arrays are a displacement field of one
    state per step and the entry (``len(steps) + 1``), with finite particles and
    coefficients, positive dilations and finite (k, 2) tracks."""
    def damaged(what: str) -> InputError:
        return InputError(f"{path}: damaged result file ({what})")

    arrays = {"particles": particles, "dilation": dilation, "coefficients": coefficients,
              "track_reference_mm": track_ref, "track_deformed_mm": track_def}
    for name, array in arrays.items():
        if array.dtype.kind not in "fiu":
            raise damaged(f"{name}: {array.dtype} array, not numbers")
        if not np.all(np.isfinite(array)) or np.any(np.abs(array) > STORED_NUMBER_MAX):
            raise damaged(f"{name}: a non-finite or huge value")
    n = len(particles)
    if particles.ndim != 2 or particles.shape[1] != 2 or n == 0:
        raise damaged(f"particles: shape {particles.shape}, not (N, 2)")
    if dilation.shape != (n,) or not np.all(dilation > 0):
        raise damaged(f"dilation: shape {dilation.shape} or values not (N,) > 0")
    if not isinstance(steps, list) or not steps:
        raise damaged("result.steps: missing or empty")
    expected = (len(steps) + 1, n, 2)
    if coefficients.shape != expected:
        raise damaged(f"coefficients: shape {coefficients.shape}, not {expected} (one field "
                      f"per step and the entry)")
    for name in ("track_reference_mm", "track_deformed_mm"):
        array = arrays[name]
        if array.ndim != 2 or array.shape[1] != 2 or len(array) == 0:
            raise damaged(f"{name}: shape {array.shape}, not (k, 2)")


def _result_file_of(path: Path) -> Path:
    """The stored result that a ``plan-stitch --json`` file names (``result_file``)."""
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise InputError(f"{path}: file not found") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{path}: not a JSON file ({exc.__class__.__name__})") from None
    name = data.get("result_file") if isinstance(data, dict) else None
    if not isinstance(name, str) or not name:
        raise InputError(f"{path}: result_file: missing (not a plan-stitch JSON file)")
    if Path(name).suffix.lower() != ".npz":
        raise InputError(f"{path}: result_file: {name!r} is not a stored result (.npz)")
    return path.parent / name


def _result_from_meta(path, meta, r, scenario, field, track_ref, track_def):
    from stitchsim.insertion import InsertionResult, PlanReport, StepRecord
    from stitchsim.insertion.result import TissueLoad
    from stitchsim.needle_path import NeedlePath

    return InsertionResult(
        scenario=scenario, plan=r["plan"], steps=[StepRecord.from_dict(s) for s in r["steps"]],
        path=NeedlePath.from_dict(r["path"]), track_reference_mm=track_ref,
        track_deformed_mm=track_def, exit_point_mm=np.array(r["exit_point_mm"]),
        exit_point_deformed_mm=np.array(r["exit_point_deformed_mm"]),
        desired_exit_mm=np.array(r["desired_exit_mm"]),
        desired_exit_deformed_mm=np.array(r["desired_exit_deformed_mm"]),
        exit_error_mm=r["exit_error_mm"], underbite_mm=r["underbite_mm"],
        exit_error_deformed_mm=r["exit_error_deformed_mm"], exit_theta_rad=r["exit_theta_rad"],
        displacement_field=field, wall_time_s=r["wall_time_s"], timing_s=r["timing_s"],
        clamp_reaction_N=np.array(r["clamp_reaction_N"]),
        needle_force_on_tissue_N=np.array(r["needle_force_on_tissue_N"]),
        exit_crossing_check_mm=r["exit_crossing_check_mm"], exit_on_arc=r["exit_on_arc"],
        pose_miss_max_rad=r["pose_miss_max_rad"],
        grasp_force_on_tissue_N=np.array(r.get("grasp_force_on_tissue_N", [0.0, 0.0])),
        tissue_load=None if r.get("tissue_load") is None else TissueLoad.from_dict(
            r["tissue_load"]),
        report=None if meta.get("report") is None else PlanReport.from_dict(r["plan"],
                                                                            meta["report"]),
        end_reason=_end_reason(r.get("end_reason", "exit")),
        end_message=str(r.get("end_message", "")))


def _end_reason(value: Any) -> str:
    from stitchsim.insertion.result import RESULT_END_REASONS

    if value not in RESULT_END_REASONS:
        raise ValueError(f"end_reason must be one of {RESULT_END_REASONS}, got {value!r}")
    return str(value)
