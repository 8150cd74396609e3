"""Fetch predicates on hand-set observations, with values computed by hand."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from dirl_cli.envs.defs import FetchEnvDef
from dirl_cli.predicates import NAME_OR_VECTOR
from dirl_cli.predicates.fetch import REGISTRY

ROOT = Path(__file__).parents[2]
GOALS = {
    "above_corner1": (1.15, 1.0, 0.5),
    "above_corner2": (1.45, 1.0, 0.5),
    "corner1": (1.15, 1.0, 0.425),
    "corner2": (1.50, 1.05, 0.425),
}
ENV = FetchEnvDef(goals=GOALS, goal_eps={"corner2": 0.01})
OBJ = np.array([1.3, 0.75, 0.425])  # a block resting on the table


def off(x: float, y: float, z: float) -> np.ndarray:
    return np.array([x, y, z])


def obs_row(grip, obj=OBJ, fingers=(0.0, 0.0), goal=(1.2, 0.8, 0.6)) -> np.ndarray:
    """A 31-dim observation with the fields the predicates read set, the rest junk."""
    s = np.full(31, 7.0)  # junk where nothing may be read
    grip, obj, goal = (np.asarray(x, dtype=float) for x in (grip, obj, goal))
    s[0:3], s[3:6], s[6:9] = grip, obj, obj - grip
    s[9:11] = fingers
    s[25:28], s[28:31] = goal, goal - obj
    return s


def value(name: str, *rows: np.ndarray, args: tuple = ()) -> np.ndarray:
    return REGISTRY.get(name).bind(args, ENV)(np.stack(rows))


def test_registry_names_and_signatures():
    assert REGISTRY.kind == "fetch"
    assert REGISTRY.names() == ["HoldingObj", "LiftedObj", "NearObj", "ObjAt"]
    assert REGISTRY.get("ObjAt").params == (("goal", NAME_OR_VECTOR),)
    for name in ("NearObj", "HoldingObj", "LiftedObj"):
        assert REGISTRY.get(name).params == ()


def test_near_obj():
    up = OBJ + off(0, 0, 0.065)
    rows = [
        obs_row(up, fingers=(0.05, 0.05)),  # exactly there, fully open: 0.03
        obs_row(up + off(0.03, 0.04, 0), fingers=(0.05, 0.05)),  # 5 cm off: 0.03 - 0.05
        obs_row(up, fingers=(0.04, 0.04)),  # width 0.08: 0.03 - 0.02
        obs_row(up + off(0, 0.02, 0), fingers=(0.03, 0.05)),  # || (0, .02, 0, -.02) ||
        obs_row(OBJ, fingers=(0.0, 0.0)),  # closed, at the block: || (0, 0, -.065, -.1) ||
    ]
    expected = [0.03, -0.02, 0.01, 0.03 - np.sqrt(0.0008), 0.03 - np.sqrt(0.065**2 + 0.1**2)]
    np.testing.assert_allclose(value("NearObj", *rows), expected, atol=1e-12)


def test_holding_obj():
    rows = [
        obs_row(OBJ, fingers=(0.0225, 0.0225)),  # at it, width 0.045: 0.03
        obs_row(OBJ + off(0, 0.03, 0.04), fingers=(0.0225, 0.0225)),  # 5 cm off: -0.02
        obs_row(OBJ + off(0.01, 0, 0), fingers=(0.0325, 0.0325)),  # || (.01, 0, 0, .02) ||
        obs_row(OBJ + off(0, 0, 0.065), fingers=(0.05, 0.05)),  # the NearObj pose does not hold
    ]
    expected = [0.03, -0.02, 0.03 - np.sqrt(0.0005), 0.03 - np.sqrt(0.065**2 + 0.055**2)]
    np.testing.assert_allclose(value("HoldingObj", *rows), expected, atol=1e-12)


def test_lifted_obj():
    rows = [obs_row(OBJ, obj=OBJ + off(0, 0, dz)) for dz in (0.0, 0.025, 0.075)]
    np.testing.assert_allclose(value("LiftedObj", *rows), [-0.025, 0.0, 0.05], atol=1e-12)
    assert not (value("LiftedObj", rows[1]) > 0).any()  # strictly above 0.45


def test_obj_at_random_goal():
    goal = np.array([1.2, 0.8, 0.6])
    rows = [
        obs_row(goal, obj=goal, fingers=(0.0225, 0.0225), goal=goal),  # 0.05
        obs_row(goal, obj=goal - off(0.06, 0.08, 0), fingers=(0.0225, 0.0225), goal=goal),  # -0.05
        obs_row(goal, obj=goal, fingers=(0.05, 0.05), goal=goal),  # width 0.1: 0.05 - 0.055
    ]
    np.testing.assert_allclose(
        value("ObjAt", *rows, args=("goal",)), [0.05, -0.05, -0.005], atol=1e-12
    )


@pytest.mark.parametrize(
    ("name", "offset", "expected"),
    [
        ("corner2", (0, 0, 0), 0.01),  # goal_eps 0.01
        ("corner2", (0, 0, 0.02), -0.01),
        ("above_corner1", (0, 0, 0.03), 0.02),  # default 0.05
        ("corner1", (0.03, 0.04, 0), 0.0),
        ("above_corner2", (0, -0.1, 0), -0.05),
    ],
)
def test_obj_at_fixed_goals(name, offset, expected):
    obj = np.asarray(GOALS[name]) + offset
    row = obs_row(obj, obj=obj, fingers=(0.05, 0.05))  # the width does not matter here
    np.testing.assert_allclose(value("ObjAt", row, args=(name,)), [expected], atol=1e-12)


def test_obj_at_vector_literal():
    row = obs_row(OBJ, obj=(1.0, 1.0, 1.04))
    np.testing.assert_allclose(value("ObjAt", row, args=((1.0, 1.0, 1.0),)), [0.01], atol=1e-12)


def test_vectorised_over_batches_and_single_rows():
    rows = np.stack(
        [
            obs_row(OBJ + off(0, 0, 0.065 + dz), fingers=(0.05, 0.05))
            for dz in np.linspace(0, 0.1, 7)
        ]
    )
    atoms = [("NearObj", ()), ("HoldingObj", ()), ("LiftedObj", ()), ("ObjAt", ("goal",))]
    for name, args in [*atoms, ("ObjAt", ("corner2",))]:
        f = REGISTRY.get(name).bind(args, ENV)
        out = f(rows)
        assert out.shape == (7,)
        np.testing.assert_allclose([f(r) for r in rows], out)  # one row (31,) gives a scalar


def test_on_real_start_states():
    """Start of an episode: block on the table, gripper closed and above it: nothing holds."""
    pytest.importorskip("mujoco")
    from dirl_cli.envs.fetch import FetchSim

    sim = FetchSim(ENV)
    try:
        obs = sim.reset(sim.initial_states(8, np.random.default_rng(0)))
    finally:
        sim.close()
    lifted = value("LiftedObj", *obs)
    np.testing.assert_allclose(lifted, obs[:, 5] - 0.45)
    assert (lifted < 0).all()
    width = obs[:, 9] + obs[:, 10]
    d = obs[:, 0:3] - obs[:, 3:6] - [0, 0, 0.065]
    expected = 0.03 - np.sqrt((d**2).sum(1) + (width - 0.1) ** 2)
    np.testing.assert_allclose(value("NearObj", *obs), expected)
    assert (value("NearObj", *obs) < 0).all()
    assert (value("HoldingObj", *obs) < 0).all()


@pytest.mark.parametrize(
    ("arg", "message"),
    [
        ("corner_1", "unknown goal `corner_1`; did you mean `corner1`?"),
        ("goals", "unknown goal `goals`; did you mean `goal`?"),
        ("above_corner3", "unknown goal `above_corner3`; did you mean `above_corner2`?"),
        ((1.0, 2.0), "ObjAt takes a point [x, y, z], got 2 coordinates"),
    ],
)
def test_validate_messages(arg, message):
    decl = REGISTRY.get("ObjAt")
    assert decl.validate((arg,), ENV) == message
    with pytest.raises(ValueError, match=r"ObjAt|unknown goal"):
        decl.bind((arg,), ENV)


@pytest.mark.parametrize("arg", ["goal", *GOALS, (1.0, 2.0, 3.0)])
def test_validate_accepts(arg):
    assert REGISTRY.get("ObjAt").validate((arg,), ENV) is None


def test_spec_atoms_check_against_the_env_file():
    """Through the parser and the binder, with the shipped envs/fetch.yaml."""
    from dirl_cli.predicates.bind import check_spec
    from dirl_cli.spec.parser import parse_spec
    from dirl_cli.task.config import load_env_file

    env = load_env_file(ROOT / "envs" / "fetch.yaml")
    assert env.goals == {k: tuple(v) for k, v in GOALS.items()}
    assert env.goal_eps == {"corner2": 0.01}
    ok = parse_spec(
        "NearObj; HoldingObj; LiftedObj; ((ObjAt(above_corner1); ObjAt(corner1)) "
        "or (ObjAt(above_corner2); ObjAt(corner2)))"
    )
    assert check_spec(ok, REGISTRY, env) == []
    (err,) = check_spec(parse_spec("NearObj; ObjAt(corner3)"), REGISTRY, env)
    assert "unknown goal `corner3`; did you mean `corner" in str(err)
