"""What a `kind: gymnasium` world states in YAML (issue 27): derived coordinates compiled
into predicate programs (and exported), emptiness from the observation space's bounds,
walls from a maze map or boxes, each mistake a located one-line error."""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pytest

from dirl_cli.task.config import load_env_file
from tests.conftest import cli as run_cli

gym = pytest.importorskip("gymnasium")

from dirl_cli.envs.gymnasium_env import predicate_registry  # noqa: E402


def has(*mods: str) -> bool:
    from importlib.util import find_spec

    return all(find_spec(m) is not None for m in mods)


needs_robotics = pytest.mark.skipif(
    not has("mujoco", "gymnasium_robotics"), reason="gymnasium-robotics (fetch extra) not installed"
)


def cli(capsys, *args) -> tuple[int, str]:
    code, out, err = run_cli(capsys, *args)
    return code, out + err


def write(tmp: Path, name: str, body: str) -> Path:
    p = tmp / name
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(textwrap.dedent(body))
    return p


ACROBOT = """\
kind: gymnasium
env_id: Acrobot-v1
state: attributes
state_attributes: [state]
observation:
  - {names: [c1, s1, c2, s2, w1, w2]}
derived:
  tip: -c1 - (c1*c2 - s1*s2)
  half: tip / 2 + 0 * max(abs(w1), w2, -3) + sqrt(c1^2)
atoms:
  tip_above: {params: [h], halfspace: {dims: [tip], normal: [1], offset: h}}
  near: {params: [a, b], ball: {dims: [tip, w1], center: [a, b], radius: 0.5}}
  band: {params: [a, b], box: {dims: [half, c1], low: [a, a], high: [b, b]}}
"""


def _acrobot_obs(rng, n):
    t1, t2 = rng.uniform(-np.pi, np.pi, (2, n))
    w = rng.uniform(-4, 4, (2, n))
    return t1, t2, np.stack([np.cos(t1), np.sin(t1), np.cos(t2), np.sin(t2), w[0], w[1]], axis=1)


def test_derived_coordinates_are_the_expressions(tmp_path):
    env = load_env_file(write(tmp_path, "envs/acro.yaml", ACROBOT))
    reg = predicate_registry(env)
    rng = np.random.default_rng(0)
    t1, t2, o = _acrobot_obs(rng, 200)
    tip = -np.cos(t1) - np.cos(t1 + t2)  # the tip's height, from the angles themselves
    np.testing.assert_allclose(reg.get("tip_above").bind((0.5,), env)(o), tip - 0.5, atol=1e-12)
    near = reg.get("near").bind((1.0, 0.0), env)(o)
    np.testing.assert_allclose(near, 0.5 - np.hypot(tip - 1.0, o[:, 4]), atol=1e-12)
    half = tip / 2 + np.abs(o[:, 0])
    m = np.minimum(np.minimum(half + 1, 1 - half), np.minimum(o[:, 0] + 1, 1 - o[:, 0]))
    band = reg.get("band").bind((-1.0, 1.0), env)(o)
    inside = m > 0
    np.testing.assert_allclose(band[inside], m[inside], atol=1e-12)
    assert (band[~inside] <= 0).all()


@pytest.mark.parametrize(
    "expr, column, message",
    [
        ("-c1 - (c1*c2 - s1*q2)", 18, "`q2` names no observation coordinate"),
        ("c1 $ 2", 3, "unexpected `$`"),
        ("c1 *", 4, "ends too early"),
        ("c1 / c2", 5, "divide only by a number"),
        ("cos(c1)", 0, "unknown function `cos`"),
        ("c1 ^ 9", 5, "a power is a whole number from 1 to 8"),
        ("sqrt(c1, c2)", 0, "`sqrt` takes one argument"),
        ("c1 / 0", 5, "division by zero"),
    ],
)
def test_a_bad_expression_is_located_in_it(expr, column, message, tmp_path, capsys):
    text = ACROBOT.replace("  tip: -c1 - (c1*c2 - s1*s2)", f"  tip: {expr}")
    p = write(tmp_path, "envs/acro.yaml", text)
    code, out = cli(capsys, "check", p)
    line = next(i for i, t in enumerate(text.splitlines(), 1) if t.startswith("  tip:"))
    assert code == 1 and message in out and "Traceback" not in out, out
    assert f"{p}:{line}:{len('  tip: ') + 1 + column}:" in out, out


def test_derived_names_are_checked(tmp_path, capsys):
    for body, message in (
        ("derived: {c1: s1}\n", "already an observation coordinate"),
        ("derived: {a: b, b: c1}\n", "`b` names no observation coordinate nor an earlier"),
        ("derived: [c1]\n", "`derived` must map names"),
    ):
        text = (
            ACROBOT.split("derived:")[0]
            + body
            + "atoms: {up: {halfspace: {dims: [c1], normal: [1], offset: 0}}}\n"
        )
        p = write(tmp_path, "envs/d.yaml", text)
        code, out = cli(capsys, "check", p)
        assert code == 1 and message in out and f"{p}:" in out and "Traceback" not in out, out


CARTPOLE = """\
kind: gymnasium
env_id: CartPole-v1
state: attributes
state_attributes: [state]
observation:
  - {names: [x, v, theta, omega]}
atoms:
  right_of: {params: [p], halfspace: {dims: [x], normal: [1], offset: p}}
  upright: {params: [a], box: {dims: [theta], low: [-a], high: [a]}}
"""


def test_a_region_beyond_the_observation_bounds_is_named(tmp_path, capsys):
    write(tmp_path, "envs/cartpole.yaml", CARTPOLE)
    bad = write(tmp_path, "beyond.yaml", "env: cartpole\nspec: right_of(10)\n")
    code, out = cli(capsys, "check", bad)
    assert code == 1 and "`right_of(10)`" in out and "x in [-4.8, 4.8]" in out, out
    assert "the task cannot succeed" in out and "Traceback" not in out
    # an empty subgoal on one branch only: a warning, and the check passes
    side = write(
        tmp_path,
        "side.yaml",
        "env: cartpole\nspec: right_of(0.5); (right_of(10) or upright(0.1))\n",
    )
    code, out = cli(capsys, "check", side)
    assert code == 0 and "warning" in out and "right_of(10)" in out, out
    fine = write(
        tmp_path, "fine.yaml", "env: cartpole\nspec: right_of(4.5) ensuring upright(0.15)\n"
    )
    code, out = cli(capsys, "check", fine)
    assert code == 0 and "warning" not in out, out
    # `dirl train` refuses it before training
    code, out = cli(capsys, "train", bad, "--out", tmp_path / "run")
    assert code == 1 and "right_of(10)" in out and not (tmp_path / "run" / "edges").exists(), out


def test_the_intervals_are_sound():
    from dirl_cli.predicates.derived import compile_derived
    from dirl_cli.predicates.intervals import bounds

    names = ["a", "b", "c"]
    exprs = compile_derived(
        {
            "p": "a*b - c^2",
            "q": "max(abs(a - 1), sqrt(b*b + 1)) - min(c, a, -b)",
            "r": "-(p * q) / 3",
        },
        names,
    )
    from dirl_cli.predicates.program import Program

    rng = np.random.default_rng(2)
    for _ in range(20):
        lo = rng.uniform(-3, 1, 3)
        hi = lo + rng.uniform(0, 3, 3)
        pts = rng.uniform(lo, hi, (2000, 3))
        for e in exprs.values():
            v = Program(e)(pts)
            b = bounds(e, lo, hi)
            assert b[0] - 1e-9 <= v.min() and v.max() <= b[1] + 1e-9


MAZE = """\
kind: gymnasium
env_id: gymnasium_robotics:PointMaze_Medium-v3
kwargs: {continuing_task: true, reset_target: false}
observation:
  - {key: observation, names: [x, y, vx, vy]}
atoms:
  at: {params: [cx, cy], ball: {dims: [x, y], center: [cx, cy], radius: 0.4}}
plot: {x: x, y: y}
walls: {dims: [x, y], maze: env}
pool: 2  # a PointMaze instance holds about 12 MB: a picture's 50 starts need only 2
"""


@needs_robotics
def test_maze_walls_from_the_envs_own_map(tmp_path, capsys):
    write(tmp_path, "envs/maze.yaml", MAZE)
    ok = write(tmp_path, "ok.yaml", "env: maze\nspec: at(2.5, -2.5); at(-2.5, -1.5)\n")
    assert cli(capsys, "check", ok)[0] == 0
    wall = write(
        tmp_path, "wall.yaml", "env: maze\nspec: at(0.5, -2.5)\n"
    )  # row 6, column 4: a wall
    code, out = cli(capsys, "check", wall)
    assert code == 1 and "inside a wall of the maze" in out, out
    out_of = write(tmp_path, "out.yaml", "env: maze\nspec: at(2.5, -2.5); at(20, 20)\n")
    code, out = cli(capsys, "check", out_of)
    assert code == 1 and "`at(20, 20)`" in out and "outside the world" in out, out
    assert "x in [-4, 4], y in [-4, 4]" in out


def test_walls_as_boxes(tmp_path, capsys):
    from dirl_cli.envs.gymnasium_env import walls_of

    body = CARTPOLE + "walls: {dims: [x, theta], boxes: [{low: [1, -1], high: [2, 1]}]}\n"
    env = load_env_file(write(tmp_path, "envs/cartpole.yaml", body))
    grid = walls_of(env)
    x, a = float(np.float32(4.8)), float(np.float32(0.41887903))  # the observation space's
    assert grid.extent == ((-x, -a), (x, a))
    assert grid.is_free(np.array([[0.0, 0.0], [1.5, 0.0], [2.5, 0.1]])).tolist() == [
        True,
        False,
        True,
    ]
    inside = write(tmp_path, "in.yaml", "env: cartpole\nspec: right_of(1.2) & !right_of(1.8)\n")
    code, out = cli(capsys, "check", inside)
    assert code == 1 and "inside the declared walls" in out, out
    # the wall spans every angle the observation bounds allow: past it no free cell leads
    code, out = cli(
        capsys, "check", write(tmp_path, "past.yaml", "env: cartpole\nspec: right_of(2.2)\n")
    )
    assert code == 1 and "no chain of free cells of the walls" in out, out
    ok = write(tmp_path, "near.yaml", "env: cartpole\nspec: right_of(0.5)\n")
    assert cli(capsys, "check", ok)[0] == 0


@pytest.mark.parametrize(
    "walls, where, message",
    [
        (
            "walls: {dims: [x, q], boxes: [{low: [0, 0], high: [1, 1]}]}",
            "walls",
            "`q` names no observation coordinate",
        ),
        (
            "walls: {dims: [x, theta], boxes: [{low: [2, 0], high: [1, 1]}]}",
            "walls",
            "`low` must be below `high`",
        ),
        ("walls: {dims: [x, theta]}", "walls", "give `maze`"),
        ("walls: {dims: [x, theta], mazes: env}", "walls", "did you mean `maze`"),
        ("walls: {dims: [x, theta], maze: [[1, 0], [1]]}", "walls", "row 1 has 1 cells"),
        ("walls: {dims: [x, theta], maze: env}", "walls", "takes no `maze_map`"),
        (
            "walls: {dims: [x, theta], boxes: [{low: [0, 0], high: [1, 1]}], route: yes please}",
            "walls",
            "`route` is true or false",
        ),
    ],
)
def test_bad_walls_are_located(walls, where, message, tmp_path, capsys):
    text = CARTPOLE + walls + "\n"
    p = write(tmp_path, "envs/w.yaml", text)
    code, out = cli(capsys, "check", p)
    line = next(i for i, t in enumerate(text.splitlines(), 1) if t.startswith(where))
    assert code == 1 and message in out and f"{p}:{line}:" in out and "Traceback" not in out, out


def test_a_world_without_the_new_fields_keeps_its_identity(tmp_path):
    from dirl_cli.store import world_identity

    env = load_env_file(write(tmp_path, "envs/cartpole.yaml", CARTPOLE))
    ident = world_identity(env, "restore")
    assert "derived" not in ident["definition"] and "walls" not in ident["definition"]
    walled = load_env_file(
        write(
            tmp_path,
            "envs/c2.yaml",
            CARTPOLE + "walls: {dims: [x, theta], boxes: [{low: [1, -1], high: [2, 1]}]}\n",
        )
    )
    assert world_identity(walled, "restore")["definition"]["walls"]


def test_probe_reports_ranges_atoms_and_a_time_scale(tmp_path, capsys):
    write(tmp_path, "envs/cartpole.yaml", CARTPOLE)
    task = write(
        tmp_path,
        "t.yaml",
        "env: cartpole\nspec: (right_of(0.5) ensuring upright(0.15)); right_of(2)\n",
    )
    code, out = cli(capsys, "probe", task, "--episodes", "8", "--steps", "60")
    assert code == 0, out
    assert "the env ended 8 of 8 rollouts early" in out  # a falling pole ends CartPole
    assert "x  " in out and "bounds [-4.8, 4.8]" in out
    assert "right_of(2): [" in out and "never true" in out.split("right_of(2)")[1].splitlines()[0]
    assert (
        "suggested steps_per_edge: 200 (CartPole-v1's max_episode_steps, 500, capped at 200)" in out
    )
    code, out = cli(
        capsys, "probe", tmp_path / "envs" / "cartpole.yaml", "--episodes", "2", "--steps", "5"
    )
    assert code == 0 and "atoms of the spec" not in out, out
    bad = write(tmp_path, "bad.yaml", "env: cartpole\nspec: right_of(1, 2)\n")
    code, out = cli(capsys, "probe", bad)
    assert code == 1 and "Traceback" not in out and "bad.yaml" in out, out


def test_init_accepts_the_users_own_env_file(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    write(tmp_path, "worlds/acro.yaml", ACROBOT)
    code, out = cli(capsys, "init", "tasks/mine", "--env", "worlds/acro.yaml")
    assert code == 0, out
    text = (tmp_path / "tasks" / "mine.yaml").read_text()
    assert (
        'env: "../worlds/acro.yaml"' in text and "# predicates: band(a: number, b: number)" in text
    )
    assert cli(capsys, "check", tmp_path / "tasks" / "mine.yaml")[0] == 0
    code, out = cli(capsys, "init", "x", "--env", "worlds/none.yaml")
    assert code == 1 and "file not found" in out and "Traceback" not in out


def test_the_gymnasium_kind_declares_its_abilities(tmp_path):
    from dirl_cli.envs import abilities as ab
    from dirl_cli.spec.parser import parse_predicate

    env = load_env_file(write(tmp_path, "envs/cartpole.yaml", CARTPOLE))
    scale = ab.get(env, ab.TimeScale)
    assert scale.steps_per_edge() == 200
    assert scale.describe() == "CartPole-v1's max_episode_steps, 500, capped at 200"
    assert ab.get(env, ab.RouteShaping) is None  # no walls declared
    empty = ab.get(env, ab.RegionEmptiness)
    assert empty.region_empty(parse_predicate("right_of(10)"), None) is True
    assert empty.region_empty(parse_predicate("right_of(1)"), None) is None
    timed = load_env_file(
        write(
            tmp_path,
            "envs/t.yaml",
            CARTPOLE + "wrappers: [{name: TimeLimit, max_episode_steps: 40}]\n",
        )
    )
    assert ab.get(timed, ab.TimeScale).steps_per_edge() == 40


def test_the_worlds_time_scale_sets_steps_per_edge_when_nothing_else_does(tmp_path, capsys):
    from dirl_cli.task.config import load_task

    write(tmp_path, "envs/cartpole.yaml", CARTPOLE)
    bare = load_task(write(tmp_path, "bare.yaml", "env: cartpole\nspec: right_of(0.5)\n"))
    assert bare.train.steps_per_edge == 200 and "CartPole-v1's max_episode_steps" in bare.time_scale
    own = load_task(
        write(
            tmp_path,
            "own.yaml",
            "env: cartpole\nspec: right_of(0.5)\ntrain: {steps_per_edge: 30}\n",
        )
    )
    assert own.train.steps_per_edge == 30 and own.time_scale == ""
    write(tmp_path, "envs/cp2.yaml", CARTPOLE + "train: {steps_per_edge: 50}\n")
    world = load_task(write(tmp_path, "w.yaml", "env: cp2\nspec: right_of(0.5)\n"))
    assert world.train.steps_per_edge == 50 and world.time_scale == ""
    never = write(tmp_path, "never.yaml", "env: cartpole\nspec: right_of(10)\n")  # refused at once
    code, out = cli(capsys, "train", never, "--out", tmp_path / "run")
    assert code == 1 and "note: train.steps_per_edge: 200, the world's time scale" in out, out


@needs_robotics
def test_route_shaping_and_reachability_along_the_maze(tmp_path):
    from dirl_cli.envs import abilities as ab
    from dirl_cli.predicates.bind import bind_atoms, compile_pred
    from dirl_cli.spec.parser import parse_predicate

    assert ab.get(load_env_file(write(tmp_path, "envs/plain.yaml", MAZE)), ab.RouteShaping) is None
    routed = MAZE.replace("maze: env}", "maze: env, route: true}")
    env = load_env_file(write(tmp_path, "envs/maze.yaml", routed))
    shaping = ab.get(env, ab.RouteShaping)
    pred = parse_predicate("at(2.5, -2.5)")
    target = compile_pred(pred, bind_atoms(pred, predicate_registry(env), env))
    shaped = shaping.route_reward(target, None)
    assert shaped is not None
    # (0.5, -1.5) is 2.2 from the target in a straight line, but the wall at row 6,
    # column 4 and row 5, column 5 make the route longer: the shaped value is lower
    near = np.array([[0.5, -1.5, 0.0, 0.0]])
    assert shaped(near)[0] < target(near)[0] - 0.5
    inside = np.array([[2.5, -2.45, 0.0, 0.0]])
    assert shaped(inside)[0] == target(inside)[0]  # the target's own value inside it
    # along the route the shaped value rises: no maximum outside the target
    path = np.array(
        [
            [-2.5, -1.5],
            [-2.5, -2.5],
            [-1.5, -2.5],
            [-0.5, -2.5],
            [-0.5, -1.5],
            [0.5, -1.5],
            [0.5, -0.5],
            [1.5, -0.5],
            [2.5, -0.5],
            [2.5, -1.5],
            [2.5, -2.2],
        ]
    )
    vals = shaped(np.concatenate([path, np.zeros((len(path), 2))], axis=1))
    assert (np.diff(vals) > 0).all(), vals
    reach = ab.get(env, ab.Reachability)
    assert reach.reachable(target, None, near, 100).tolist() == [True]


def test_the_adroit_notice_is_dropped(tmp_path):
    import subprocess
    import sys

    if not has("gymnasium_robotics"):
        pytest.skip("gymnasium-robotics not installed")
    root = Path(__file__).resolve().parents[2]
    r = subprocess.run(
        [sys.executable, "-c", "import dirl_cli, gymnasium_robotics"],
        capture_output=True,
        text=True,
        cwd=root,
        env={"PYTHONPATH": str(root), "PATH": ""},
        timeout=120,
    )
    assert r.returncode == 0 and "Adroit" not in r.stderr + r.stdout, r.stderr


@needs_robotics
def test_the_maze_walls_are_in_the_picture(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    from dirl_cli.plots.gym_world import wall_boxes

    env = load_env_file(write(tmp_path, "envs/maze.yaml", MAZE))
    boxes = wall_boxes(env, 0, 1)
    assert len(boxes) == 8 * 8 - 26  # PointMaze Medium: 26 free cells of 64
    assert ((-4.0, -4.0), (-3.0, -3.0)) in boxes  # the bottom-left corner is a wall
    task = write(tmp_path, "ok.yaml", "env: maze\nspec: at(2.5, -2.5)\n")
    code, out = cli(capsys, "show", task, "--plot", tmp_path / "maze.png")
    assert code == 0 and (tmp_path / "maze.png").stat().st_size > 0, out


ZIG = """\
kind: gymnasium
env_id: dirl_cli.examples.pointmass:PointMassEnv
kwargs: {start: [-2.0, 2.0], start_spread: 0.3}
observation:
  - {names: [x, y, vx, vy]}
atoms:
  at: {params: [cx, cy], ball: {dims: [x, y], center: [cx, cy], radius: 0.5}}
  box_at: {params: [a, b], box: {dims: [x, y], low: [a, b], high: [3, 3]}}
walls:
  dims: [x, y]
  cell: 2
  maze: [[1, 1, 1, 1, 1], [1, 0, 0, 0, 1], [1, 1, 1, 0, 1], [1, 0, 0, 0, 1], [1, 1, 1, 1, 1]]
"""
"""A zig-zag corridor of cells of side 2 on the point mass's plane: from the top-left cell
(-2, 2) right to (2, 2), down to (2, -2), left to (-2, -2)."""


def _bound_zig(tmp_path, spec: str, env: str = ZIG):
    from dirl_cli.task.bind import bind_task
    from dirl_cli.task.config import load_task
    from dirl_cli.task.regions import edge_ground

    write(tmp_path, "envs/zig.yaml", env)
    # steps_per_edge set: no route horizons, so the edge stays whole (not split into legs)
    task = f"env: zig\nspec: {spec}\ntrain: {{steps_per_edge: 200}}\n"
    bound = bind_task(load_task(write(tmp_path, "t.yaml", task)))
    edge = bound.graph.edges[0]
    starts = bound.sim.initial_states(8, np.random.default_rng(0))
    return bound, edge, starts, *edge_ground(bound, edge)


def test_route_length_and_waypoints_along_the_walls(tmp_path):
    from dirl_cli.envs import abilities as ab
    from dirl_cli.envs.gym_abilities import leg_steps, motion

    bound, edge, starts, target, safe = _bound_zig(tmp_path, "at(-2, -2)")
    routes = ab.get(bound, ab.RouteLength)
    assert isinstance(routes, ab.RouteLength) and isinstance(routes, ab.EdgeAdvice)
    v, a = motion(bound.task.env)
    assert v == pytest.approx(1.0, abs=0.01) and a == pytest.approx(0.25)  # 0.5 v + 0.5 a
    steps = routes.route_steps(target, safe, starts)
    # three straight legs of 4 (stopping at both turns), each 4 / v + v / a steps
    assert steps == pytest.approx(np.full(8, 3 * leg_steps(4.0, v, a)), abs=1.5)
    assert routes.why_unreachable(target, safe, starts) == ""
    assert routes.waypoints(target, safe, starts, 200) == ["at(2, 2)", "at(2, -2)"]
    # legs of at most 6 steps: every cell centre on the way is a waypoint
    assert routes.waypoints(target, safe, starts, 6) == [
        "at(0, 2)", "at(2, 2)", "at(2, 0)", "at(2, -2)", "at(0, -2)"
    ]  # fmt: skip
    lines = routes.advice(bound, edge, starts)
    assert "stopping at each turn" in lines[0]
    assert "`at(2, 2); at(2, -2); at(-2, -2)`" in lines[1], lines
    assert "`route: true` under `walls:`" in lines[2], lines


def test_a_cell_no_route_reaches_is_named(tmp_path):
    from dirl_cli.envs import abilities as ab

    shut = ZIG.replace("[1, 0, 0, 0, 1], [1, 1, 1, 1, 1]]", "[1, 0, 1, 0, 1], [1, 1, 1, 1, 1]]")
    bound, edge, starts, target, safe = _bound_zig(tmp_path, "at(-2, -2)", shut)
    routes = ab.get(bound, ab.RouteLength)
    assert np.isinf(routes.route_steps(target, safe, starts)).all()
    assert "no chain of free cells" in routes.why_unreachable(target, safe, starts)
    assert routes.waypoints(target, safe, starts, 200) is None
    assert routes.advice(bound, edge, starts)[0].startswith("  unreachable: no chain")


def test_without_a_ball_atom_no_waypoint_is_named(tmp_path):
    from dirl_cli.envs import abilities as ab

    boxes_only = ZIG.replace(
        "  at: {params: [cx, cy], ball: {dims: [x, y], center: [cx, cy], radius: 0.5}}\n", ""
    )
    bound, edge, starts, target, safe = _bound_zig(tmp_path, "box_at(1, -3)", boxes_only)
    routes = ab.get(bound, ab.RouteLength)
    assert np.isfinite(routes.route_steps(target, safe, starts)).all()
    assert routes.waypoints(target, safe, starts, 200) is None
    assert any("no atom of the env file is a ball" in x for x in routes.advice(bound, edge, starts))


@needs_robotics
def test_the_medium_mazes_waypoints_are_its_turns(tmp_path):
    """From the top-left cell to the bottom-right one of PointMaze Medium: the waypoints
    are the four turns issue 27 wrote by hand, the route longer than the world's 200."""
    from dirl_cli.envs import abilities as ab
    from dirl_cli.spec.printer import to_text
    from dirl_cli.task.bind import bind_task
    from dirl_cli.task.config import load_task
    from dirl_cli.task.regions import edge_ground

    write(tmp_path, "envs/maze.yaml", MAZE + "reset_options: {reset_cell: [1, 1]}\n")
    # with defaults DiRL splits the edge into legs through these waypoints
    split = bind_task(load_task(write(tmp_path, "s.yaml", "env: maze\nspec: at(2.5, -2.5)\n")))
    turns = ["at(-1.5, 0.5)", "at(0.5, 0.5)", "at(0.5, -0.5)", "at(2.5, -0.5)"]
    assert [to_text(v.region) for v in split.graph.vertices if v.leg_of] == turns
    # steps_per_edge set: the edge stays whole, its route and waypoints asked for directly
    task = load_task(
        write(tmp_path, "t.yaml", "env: maze\nspec: at(2.5, -2.5)\ntrain: {steps_per_edge: 200}\n")
    )
    bound = bind_task(task)
    edge = bound.graph.edges[0]
    target, safe = edge_ground(bound, edge)
    starts = bound.sim.initial_states(8, np.random.default_rng(0))
    routes = ab.get(bound, ab.RouteLength)
    steps = routes.route_steps(target, safe, starts)
    assert (steps > 1.1 * task.train.steps_per_edge).all()
    way = routes.waypoints(target, safe, starts, task.train.steps_per_edge)
    assert way == turns


def test_the_gymnasium_kinds_defaults_keep_edges_training_below_the_floor(tmp_path):
    """A task that sets nothing: ARS's plateau rule stops no edge below 0.95 training
    success, and a world with walls sets long edges' horizons from their routes; a task
    that sets its steps keeps them on every edge."""
    from dirl_cli.task.config import load_task

    write(tmp_path, "envs/cartpole.yaml", CARTPOLE)
    bare = load_task(write(tmp_path, "bare.yaml", "env: cartpole\nspec: right_of(0.5)\n"))
    assert bare.learner.plateau_floor == 0.95 and bare.learner.step_size == 1.0
    assert bare.train.route_horizon is True
    own = load_task(
        write(
            tmp_path,
            "own.yaml",
            "env: cartpole\nspec: right_of(0.5)\ntrain: {steps_per_edge: 30, ars: {plateau_floor: 0.5}}\n",
        )
    )
    assert own.learner.plateau_floor == 0.5 and own.train.route_horizon is False


def test_a_ball_over_a_derived_coordinate_names_no_waypoint(tmp_path):
    """Only a ball on the walls' own plane names waypoints: one whose dims include a derived
    coordinate is passed over (it raised a TypeError inside bind_task once)."""
    from dirl_cli.envs.gym_abilities import waypoint_atom
    from dirl_cli.task.config import load_task

    env = ZIG.replace(
        "atoms:\n  at:",
        "derived:\n  r: x + y\natoms:\n  near: {params: [cx, cy], ball: {dims: [r, y], "
        "center: [cx, cy], radius: 0.5}}\n  at:",
    )
    write(tmp_path, "envs/zig.yaml", env)
    task = load_task(write(tmp_path, "t.yaml", "env: zig\nspec: at(-2, -2)\n"))
    text = waypoint_atom(task.env, (0, 1))
    assert text is not None and text((2.0, 2.0)) == "at(2, 2)"  # `near` skipped, `at` named
    only_near = env.replace(
        "  at: {params: [cx, cy], ball: {dims: [x, y], center: [cx, cy], radius: 0.5}}\n", ""
    )
    write(tmp_path, "envs/zig.yaml", only_near)
    task = load_task(write(tmp_path, "t.yaml", "env: zig\nspec: near(0, 2)\n"))
    assert waypoint_atom(task.env, (0, 1)) is None


def test_an_edge_out_of_a_later_vertex_is_split_from_points_of_its_region(tmp_path):
    """A gymnasium world's states cannot be drawn, so the edge out of a later vertex starts
    from the walls' free points inside its region (RegionPoints): both long edges of the
    issue's Medium task are split into legs."""
    from dirl_cli.envs import abilities as ab
    from dirl_cli.spec.printer import to_text
    from dirl_cli.task.bind import bind_task
    from dirl_cli.task.config import load_task

    write(tmp_path, "envs/maze.yaml", MAZE + "reset_options: {reset_cell: [1, 1]}\n")
    spec = "at(2.5, -2.5); at(-2.5, -1.5)"
    bound = bind_task(load_task(write(tmp_path, "t.yaml", f"env: maze\nspec: {spec}\n")))
    points = ab.get(bound, ab.RegionPoints)
    region = bound.pred_fn(bound.graph.region(1))
    pts = points.region_starts(region, 64)
    assert 0 < len(pts) <= 64 and (np.asarray(region(pts)) > 0).all()
    assert points.region_starts(bound.pred_fn(bound.graph.region(1)), 64).tolist() == pts.tolist()
    legs = {v.leg_of for v in bound.graph.vertices if v.leg_of}
    assert legs == {"0-1", "1-2"}
    last = [to_text(v.region) for v in bound.graph.vertices if v.leg_of == "1-2"]
    assert last[0] == "at(2.5, -0.5)" and len(last) >= 2


def test_the_walls_raster_is_evaluated_a_chunk_at_a_time_with_the_same_values(
    tmp_path, monkeypatch
):
    """Predicates over the walls' raster are evaluated on observation rows built a chunk at
    a time (a world of many coordinates never holds the whole raster's rows): the routes,
    waypoints and region points are those of one evaluation over every row."""
    from dirl_cli.envs import abilities as ab
    from dirl_cli.envs import gym_abilities

    bound, _edge, starts, target, safe = _bound_zig(tmp_path, "at(-2, -2)")
    routes = ab.get(bound, ab.RouteLength)
    whole = (
        routes.route_steps(target, safe, starts),
        routes.waypoints(target, safe, starts, 6),
        routes.region_starts(target, 64),
    )
    monkeypatch.setattr(gym_abilities, "OBS_FLOATS", 12)  # three rows of four at a time
    chunked = (
        routes.route_steps(target, safe, starts),
        routes.waypoints(target, safe, starts, 6),
        routes.region_starts(target, 64),
    )
    assert np.array_equal(whole[0], chunked[0]) and whole[1] == chunked[1]
    assert np.array_equal(whole[2], chunked[2]) and len(whole[2]) > 0


def test_probe_notes_an_and_or_of_atoms_in_different_scales(tmp_path, capsys):
    from dirl_cli.spec.ast import Atom
    from dirl_cli.spec.parser import parse_spec
    from dirl_cli.views.probe import MIXED_SCALES, mixed_scales

    x, theta = Atom("right_of", (1,)), Atom("upright", (1,))
    spans = {x: 1.0, theta: 100.0, Atom("right_of", (2,)): 1.0}  # 100x, under `&` under `|`
    spec = parse_spec("achieve right_of(1); (right_of(2) | (right_of(1) & upright(1)))")
    spans_of = [("right_of(2)", 1.0), ("right_of(1)", 1.0), ("upright(1)", 100.0)]
    assert mixed_scales(spec, spans) == [("right_of(2) | right_of(1) & upright(1)", spans_of)]
    inner = parse_spec("achieve right_of(1) | (right_of(1) & upright(1))")  # the outermost
    assert [t for t, _ in mixed_scales(inner, spans)] == ["right_of(1) | right_of(1) & upright(1)"]
    assert mixed_scales(spec, spans | {theta: MIXED_SCALES * 0.99}) == []
    # the CLI: CartPole's cart position (metres) and pole angle (radians) under random actions
    write(tmp_path, "envs/cartpole.yaml", CARTPOLE + "  fast: {params: [w], halfspace: {dims: [omega], normal: [1], offset: w}}\n")  # fmt: skip
    task = write(tmp_path, "t.yaml", "env: cartpole\nspec: right_of(0.1) & upright(0.01)\n")
    code, out = cli(capsys, "probe", task, "--episodes", "8", "--steps", "60")
    assert code == 0 and "note:" not in out, out  # spans within 10x of each other
    task = write(tmp_path, "t2.yaml", "env: cartpole\nspec: upright(0.01) & fast(100)\n")
    code, out = cli(capsys, "probe", task, "--episodes", "8", "--steps", "60")
    assert code == 0 and "note: in `upright(0.01) & fast(100)` the atoms' values span" in out, out
    assert '"Atoms in different units"' in out
