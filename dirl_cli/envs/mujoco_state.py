"""Saving and restoring the state of any MuJoCo-based gymnasium env, without user code.

The state of a copy is the whole integration state of its physics (MuJoCo's
``mj_getState`` with ``mjSTATE_INTEGRATION``: time, positions, velocities, actuator
activations, controls, applied forces, mocap bodies, warm start) plus what the env keeps
beside the physics: by default every numeric numpy array attribute of the unwrapped env
(a maze's or a reacher's ``goal``, say), or the attributes an env file lists in
``state_attributes``. Restoring writes them back and runs ``mj_forward``, so derived
quantities (site positions) are those of the restored state.

The model and data are the unwrapped env's ``model``/``data`` (gymnasium's MuJoCo envs,
gymnasium-robotics), or those of one of its attributes (an env built around an inner
MuJoCo env). :func:`find_physics` says why when there are none.

Without MuJoCo (``physics=False``, the env file's ``state: attributes``) the state is the
listed attributes alone: enough for an env whose step reads nothing else (CartPole's
``state``, say).
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["MujocoState", "find_physics"]

MAX_EXTRA = 10_000
"""Largest numeric attribute saved beside the physics, in numbers."""


def _is_physics(obj: Any) -> bool:
    try:
        import mujoco
    except ImportError:
        return False
    model, data = getattr(obj, "model", None), getattr(obj, "data", None)
    return isinstance(model, mujoco.MjModel) and isinstance(data, mujoco.MjData)


def find_physics(raw: Any) -> tuple[Any, Any] | str:
    """``(model, data)`` of the unwrapped env ``raw``, or why there are none (a sentence)."""
    try:
        import mujoco  # noqa: F401
    except ImportError:
        return "mujoco is not installed (pip install mujoco)"
    if _is_physics(raw):
        return raw.model, raw.data
    for value in vars(raw).values():
        if _is_physics(value):
            return value.model, value.data
    return f"`{type(raw).__name__}` has no MuJoCo `model`/`data` (nor has any of its attributes)"


class MujocoState:
    """get/set of one env's physics plus its extra attributes, as one flat float row."""

    def __init__(self, env: Any, attributes: tuple[str, ...] | None = None, physics: bool = True):
        raw = env.unwrapped
        self.physics_size = 0
        if physics:
            import mujoco

            found = find_physics(raw)
            if isinstance(found, str):
                raise ValueError(found)
            self._mj = mujoco
            self._spec = mujoco.mjtState.mjSTATE_INTEGRATION
            model, _ = found
            self.physics_size = int(mujoco.mj_stateSize(model, self._spec))
        self.physics = physics
        if attributes is None:
            attributes = tuple(
                k
                for k, v in vars(raw).items()
                if isinstance(v, np.ndarray) and v.dtype.kind in "fiub" and 0 < v.size <= MAX_EXTRA
            )
        self.attributes = tuple(attributes)
        self._shapes: dict[str, tuple[tuple[int, ...], Any]] = {}
        for name in self.attributes:
            value = getattr(raw, name, None)
            if value is None:
                raise ValueError(f"`{type(raw).__name__}` has no attribute `{name}`")
            arr = np.asarray(value)
            if arr.dtype.kind not in "fiub":
                raise ValueError(f"attribute `{name}` of `{type(raw).__name__}` is not numeric")
            self._shapes[name] = (arr.shape, arr.dtype)
        self.size = self.physics_size + sum(
            int(np.prod(shape)) for shape, _ in self._shapes.values()
        )

    def get(self, env: Any) -> np.ndarray:
        raw = env.unwrapped
        out = np.empty(self.size)
        if self.physics:
            model, data = find_physics(raw)
            self._mj.mj_getState(model, data, out[: self.physics_size], self._spec)
        at = self.physics_size
        for name in self.attributes:
            a = np.asarray(getattr(raw, name), dtype=np.float64).reshape(-1)
            out[at : at + a.size] = a
            at += a.size
        return out

    def set(self, env: Any, row: np.ndarray) -> None:
        raw = env.unwrapped
        row = np.asarray(row, dtype=np.float64)
        if self.physics:
            model, data = find_physics(raw)
            self._mj.mj_setState(
                model, data, np.ascontiguousarray(row[: self.physics_size]), self._spec
            )
            self._mj.mj_forward(model, data)
        at = self.physics_size
        for name in self.attributes:
            shape, dtype = self._shapes[name]
            k = int(np.prod(shape))
            setattr(raw, name, row[at : at + k].reshape(shape).astype(dtype))
            at += k
