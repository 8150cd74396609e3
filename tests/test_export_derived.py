"""A derived-coordinate predicate (issue 27) compiles into every export backend: numpy,
TorchScript and ONNX give the bound predicate's values (here, after the fuzz tests: ONNX
Runtime is heavy to load, and the fuzz tests bound the process's peak memory)."""

from __future__ import annotations

import numpy as np
import pytest

from dirl_cli.task.config import load_env_file
from tests.envs.test_yaml_abilities import ACROBOT, _acrobot_obs, write

pytest.importorskip("gymnasium")

from dirl_cli.envs.gymnasium_env import predicate_registry


def test_a_derived_coordinate_predicate_exports_to_every_backend(tmp_path):
    pytest.importorskip("torch")
    from dirl_cli.export.programs import pred_program
    from dirl_cli.predicates.bind import bind_atoms, compile_pred
    from dirl_cli.spec.parser import parse_predicate
    from tests.test_export import _check_all_backends

    env = load_env_file(write(tmp_path, "envs/acro.yaml", ACROBOT))
    reg = predicate_registry(env)
    o = _acrobot_obs(np.random.default_rng(1), 300)[2]
    for text in ("tip_above(1.0)", "near(1, 0) & !band(-0.5, 0.5)", "band(0, 2) | tip_above(-1)"):
        pred = parse_predicate(text)
        fns = bind_atoms(pred, reg, env)
        _check_all_backends(pred_program(pred, fns, 6, "gymnasium"), compile_pred(pred, fns), o)
