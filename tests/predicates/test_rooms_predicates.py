"""reach / avoid of the rooms world: values, the sign rule, validation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dirl_cli.envs.rooms.envdef import RoomsEnvDef
from dirl_cli.envs.rooms.predicates import REGISTRY, CentreBoxValue
from dirl_cli.predicates import INT, AtomDecl

NINE = RoomsEnvDef(
    grid=(3, 3), blocked_doors=(((0, 1), (1, 1)), ((0, 2), (1, 2)), ((1, 1), (2, 1)))
)
SIXTEEN = RoomsEnvDef(grid=(4, 4))


def bind(name: str, row: int, col: int, envdef: RoomsEnvDef = NINE):
    decl = REGISTRY.get(name)
    assert decl is not None
    return decl.bind((row, col), envdef)


def test_registry():
    assert REGISTRY.kind == "rooms"
    assert REGISTRY.names() == ["avoid", "reach"]
    for decl in REGISTRY.decls():
        assert isinstance(decl, AtomDecl)
        assert decl.params == (("row", INT), ("col", INT))
        assert decl.doc
        assert decl.validate is not None
    assert REGISTRY.get("reach").signature() == "reach(row: int, col: int)"


# reach(2, 0): the box [23, 25] x [3, 5]
POINTS = [
    ((24.0, 4.0), 1.0),  # the centre: the largest value
    ((23.5, 4.0), 0.5),  # L-inf margin inside
    ((24.8, 3.1), 0.1),
    ((23.0, 4.0), 0.0),  # on the boundary
    ((25.0, 5.0), 0.0),  # on a corner
    ((22.0, 4.0), -1.0),  # outside: minus the L1 distance
    ((22.0, 2.0), -2.0),
    ((26.0, 7.5), -3.5),
    ((24.0, 10.0), -5.0),  # level with the box along s0: the s1 error still counts
    ((4.0, 4.0), -19.0),  # the start room
]


@pytest.mark.parametrize(("point", "value"), POINTS)
def test_reach_and_avoid_values(point, value):
    reach, avoid = bind("reach", 2, 0), bind("avoid", 2, 0)
    obs = np.array([point])
    np.testing.assert_allclose(reach(obs), [value], atol=1e-12)
    np.testing.assert_allclose(avoid(obs), [-value], atol=1e-12)


def test_boundary_rule():
    """Boundary points neither reach the box nor avoid it."""
    reach, avoid = bind("reach", 0, 0), bind("avoid", 0, 0)
    edge = np.array([[3.0, 4.0], [5.0, 3.0], [4.0, 5.0]])
    assert not np.any(reach(edge) > 0)
    assert not np.any(avoid(edge) > 0)


def test_vectorised_shapes_and_other_rooms():
    reach = bind("reach", 1, 2, SIXTEEN)  # box [13, 15] x [23, 25]
    obs = np.array([[14.0, 24.0], [14.0, 20.0], [0.0, 0.0]])
    out = reach(obs)
    assert out.shape == (3,)
    np.testing.assert_allclose(out, [1.0, -3.0, -(13 + 23)])
    assert reach(np.array([14.0, 24.0])).shape == ()
    assert reach(np.zeros((0, 2))).shape == (0,)
    assert "reach(1, 2)" in repr(reach)


def test_general_geometry():
    envdef = RoomsEnvDef(grid=(2, 2), room_size=6.0, wall=1.5, door=(2.0, 4.0))
    reach = bind("reach", 1, 1, envdef)  # corner (7.5, 7.5), box [9.5, 11.5]^2
    np.testing.assert_allclose(reach(np.array([[10.5, 10.5], [9.5, 8.5]])), [1.0, -1.0])


box_coord = st.floats(-10.0, 40.0, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(s0=box_coord, s1=box_coord, row=st.integers(0, 3), col=st.integers(0, 3))
def test_sign_rule(s0, s1, row, col):
    reach = bind("reach", row, col, SIXTEEN)
    avoid = bind("avoid", row, col, SIXTEEN)
    lo0, lo1 = 10 * row + 3, 10 * col + 3
    inside_open = lo0 < s0 < lo0 + 2 and lo1 < s1 < lo1 + 2
    outside_closed = not (lo0 <= s0 <= lo0 + 2 and lo1 <= s1 <= lo1 + 2)
    obs = np.array([[s0, s1]])
    r, a = reach(obs)[0], avoid(obs)[0]
    assert (r > 0) == inside_open
    assert (a > 0) == outside_closed
    assert r == -a
    assert r <= 1.0


@settings(max_examples=200, deadline=None)
@given(p=st.tuples(box_coord, box_coord), q=st.tuples(box_coord, box_coord))
def test_reach_is_lipschitz(p, q):
    """Continuous across the boundary: |f(p) - f(q)| <= 2 |p - q|_inf (L1 outside)."""
    reach = bind("reach", 1, 1, SIXTEEN)
    fp, fq = reach(np.array([p, q]))
    assert abs(fp - fq) <= 2 * max(abs(p[0] - q[0]), abs(p[1] - q[1])) + 1e-9


@given(
    st.lists(st.tuples(box_coord, box_coord), min_size=1, max_size=30),
    st.integers(0, 2),
    st.integers(0, 2),
)
def test_batch_equals_rows(points, row, col):
    reach = bind("reach", row, col)
    obs = np.array(points)
    np.testing.assert_array_equal(reach(obs), [reach(p) for p in obs])


def test_value_class_direct():
    f = CentreBoxValue(np.array([0.0, 0.0]), np.array([2.0, 2.0]))
    g = CentreBoxValue(np.array([0.0, 0.0]), np.array([2.0, 2.0]), sign=-1.0)
    obs = np.array([[1.0, 1.0], [3.0, 1.0]])
    np.testing.assert_array_equal(f(obs), [1.0, -1.0])
    np.testing.assert_array_equal(g(obs), [-1.0, 1.0])


@pytest.mark.parametrize("name", ["reach", "avoid"])
@pytest.mark.parametrize(
    ("args", "message"),
    [
        ((3, 0), "room (3, 0) is outside the 3 x 3 grid"),
        ((0, 3), "room (0, 3) is outside the 3 x 3 grid"),
        ((-1, 2), "room (-1, 2) is outside the 3 x 3 grid"),
        ((1.0, 2), "`row` must be an integer, got `1.0`"),
        ((1, True), "`col` must be an integer, got `True`"),
    ],
)
def test_validate_errors(name, args, message):
    decl = REGISTRY.get(name)
    assert decl.validate(args, NINE) == message
    with pytest.raises(ValueError, match=r"outside|integer"):
        decl.bind(args, NINE)


@pytest.mark.parametrize("args", [(0, 0), (2, 2), (1, 0)])
def test_validate_accepts_rooms_of_the_grid(args):
    for decl in REGISTRY.decls():
        assert decl.validate(args, NINE) is None
        assert decl.validate(args, SIXTEEN) is None
    assert REGISTRY.get("reach").validate((3, 3), SIXTEEN) is None
    assert REGISTRY.get("reach").validate((3, 3), NINE) == "room (3, 3) is outside the 3 x 3 grid"
