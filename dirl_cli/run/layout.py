"""The run directory's layout: every file and folder a run holds, declared once.

    manifest.json  task.yaml  env.yaml  curve.jsonl  lock     every run
    edges/<src>-<dst>.safetensors   an edge's policy                  (DiRL, R-avi)
    states/<src>-<dst>.npy          states the edge's estimate reached (DiRL, R-avi)
    logs/<src>-<dst>.jsonl          one line per learner iteration     (DiRL, R-avi)
    policy/final.safetensors        the final policy         (SPECTRL, TLTL, QRM, CRM, HRM)
    policy/resume.safetensors       the learner's state at the last evaluation (SPECTRL, TLTL)
    checkpoint/learner.safetensors  the learner's whole state          (QRM, CRM, HRM)
    ravi/pool-u<v>.npy, ravi/warm-<src>-<dst>.safetensors
                                    region start states, warm starts   (R-avi)

Which folders a method writes is plain data in its registry entry
(:data:`dirl_cli.core.registry.METHODS`, ``folders``). Every read and write of a run's file goes
through :func:`run_path` (the method's own files: :func:`method_file`), so a symlink on the
way out of the run is refused (:func:`dirl_cli.run.checkpoint.run_file`), and
:func:`check_paths` refuses a run whose files or declared folders lead out of it before
anything is read or written.
"""

from __future__ import annotations

from pathlib import Path, PurePosixPath

from dirl_cli.core.errors import CheckpointError
from dirl_cli.run import checkpoint as ck

MANIFEST = "manifest.json"
TASK = "task.yaml"
ENV = "env.yaml"
CURVE = "curve.jsonl"
LOCK = ck.LOCK_FILE
FILES = (MANIFEST, TASK, ENV, CURVE)
"""The files of every run (besides ``lock``, which is opened without following links)."""
EXPORT = "export"
"""Where ``dirl export`` writes by default (``export/<format>/``; not a method's folder)."""

FOLDERS: dict[str, str] = {
    "edges": "one policy per trained edge",
    "states": "the states each edge's estimate rollouts reached",
    "logs": "one line per learner iteration of each edge",
    "policy": "the final policy (and a learner's state to resume from)",
    "checkpoint": "a learner's whole state to resume from",
    "ravi": "R-avi's region start states and warm starts",
}
"""Every folder a method may write, with what it holds."""

FINAL_POLICY = "policy/final.safetensors"
RESUME_POLICY = "policy/resume.safetensors"
CHECKPOINT = "checkpoint/learner.safetensors"


def edge_weights(key: str) -> str:
    return f"edges/{key}.safetensors"


def edge_states(key: str) -> str:
    return f"states/{key}.npy"


def edge_log(key: str) -> str:
    return f"logs/{key}.jsonl"


def region_pool(vertex: int) -> str:
    return f"ravi/pool-u{vertex}.npy"


def warm_start(key: str) -> str:
    return f"ravi/warm-{key}.safetensors"


def run_path(run_dir: Path, rel: str | Path) -> Path:
    """``run_dir/rel``, refused when a symlink on the way leads out of the run."""
    return ck.run_file(run_dir, rel)


def in_folders(rel: object, folders: tuple[str, ...]) -> bool:
    """Whether ``rel`` names a file inside one of ``folders`` (relative, no ``..``)."""
    if not isinstance(rel, str) or "\\" in rel:
        return False
    p = PurePosixPath(rel)
    inside = not p.is_absolute() and ".." not in p.parts
    return inside and len(p.parts) >= 2 and p.parts[0] in folders


def method_file(run_dir: Path, rel: object, folders: tuple[str, ...]) -> Path:
    """A method's file ``rel`` (as its record names it), checked: a relative path inside
    one of the method's ``folders`` and inside the run (CheckpointError otherwise)."""
    if not in_folders(rel, folders):
        where = ", ".join(f"{f}/" for f in folders) or "no folder"
        raise CheckpointError(
            f"{run_dir}/{MANIFEST}: the recorded file {rel!r} is not inside the run's "
            f"{where}; the run is damaged"
        )
    return run_path(run_dir, rel)


def check_paths(run_dir: Path, folders: tuple[str, ...]) -> None:
    """Refuse up front a run whose files or ``folders`` lead out of it through a symlink."""
    for rel in (*FILES, *folders):
        run_path(run_dir, rel)
