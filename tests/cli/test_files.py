"""Bad input of every kind: one located message, exit code 1, no traceback."""

from pathlib import Path

import pytest

from dirl_cli.core.errors import ConfigError, DirlError, SpecError, SpecSyntaxError
from dirl_cli.task.config import load_task
from tests.conftest import dirl

ROOT = Path(__file__).resolve().parents[2]
ENVS = ROOT / "envs"


def write(tmp_path, text, name="task.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def task_text(spec="reach(2, 0); reach(0, 0)", extra=""):
    return f"env: {ENVS / 'rooms9.yaml'}\nspec: {spec}\n{extra}"


def test_minimal_task_uses_defaults(tmp_path):
    t = load_task(write(tmp_path, task_text()))
    assert t.train.algo == "ars" and t.train.steps_per_edge == 21 and t.seed == 0
    assert t.env.grid == (3, 3)


def test_env_by_name_is_found_upwards(tmp_path):
    (tmp_path / "envs").mkdir()
    (tmp_path / "envs" / "mine.yaml").write_text((ENVS / "rooms9.yaml").read_text())
    (tmp_path / "specs").mkdir()
    t = load_task(write(tmp_path / "specs", "env: mine\nspec: reach(1, 0)\n"))
    assert t.env_path == (tmp_path / "envs" / "mine.yaml").resolve()


@pytest.mark.parametrize(
    "text, where, words",
    [
        (task_text(extra="trian: {}\n"), ":3:1:", "did you mean `train`?"),
        (
            task_text(extra="train:\n  episodes_per_egde: 5\n"),
            ":4:3:",
            "did you mean `episodes_per_edge`?",
        ),
        (task_text(extra="train:\n  algo: arss\n"), ":4:9:", "did you mean `ars`?"),
        (task_text(extra="train:\n  ars: {directons: 3}\n"), ":4:9:", "did you mean `directions`?"),
        (task_text(extra="train:\n  steps_per_edge: many\n"), ":4:19:", "expected an integer"),
        (task_text(extra="seed: -1\n"), ":3:7:", "non-negative"),
        (task_text(spec="reach(2, 0) ;; reach(0, 0)"), ":2:20:", "unexpected `;`"),
        ("env: nowhere\nspec: a\n", ":1:6:", "environment `nowhere` not found"),
        ("spec: a\n", ":1:1:", "missing required key `env`"),
        ("env: [1\n", ":2:1:", "invalid YAML"),
        (task_text(extra="predicates: {top: 'reach(2, 0) &'}\n"), ":3:", "ends too early"),
    ],
)
def test_task_file_errors_are_located(tmp_path, text, where, words):
    p = write(tmp_path, text)
    with pytest.raises(DirlError) as info:
        load_task(p)
    msg = str(info.value)
    assert msg.startswith(str(p) + where), msg
    assert words in msg


def test_spec_error_points_into_block_scalar(tmp_path):
    p = write(tmp_path, f"env: {ENVS / 'rooms9.yaml'}\nspec: |\n  reach(2, 0);\n    reach(0 0)\n")
    with pytest.raises(SpecSyntaxError) as info:
        load_task(p)
    assert str(info.value).startswith(f"{p}:4:13:")
    assert "    reach(0 0)" in str(info.value)


def test_unknown_predicate_is_located_with_suggestion(tmp_path):
    from dirl_cli.envs.registry import predicate_registry
    from dirl_cli.predicates.bind import check_spec

    p = write(tmp_path, task_text(spec="reach(2, 0); raech(0, 0)"))
    t = load_task(p)
    problems = check_spec(
        t.spec, predicate_registry(t.env), t.env, path=t.spec_path, source=t.spec_source
    )
    assert len(problems) == 1 and isinstance(problems[0], SpecError)
    assert str(problems[0]).startswith(f"{p}:2:20: unknown predicate `raech`")
    assert "did you mean `reach`?" in str(problems[0])


def test_aliases_expand(tmp_path):
    t = load_task(
        write(
            tmp_path,
            task_text(
                spec="top; home", extra="predicates:\n  top: reach(2, 0)\n  home: reach(0, 0)\n"
            ),
        )
    )
    from dirl_cli.spec import to_text

    assert to_text(t.spec) == "reach(2, 0) ; reach(0, 0)"


def test_alias_cycle(tmp_path):
    with pytest.raises(ConfigError, match="refers to itself"):
        load_task(write(tmp_path, task_text(spec="a", extra="predicates:\n  a: b\n  b: a\n")))


@pytest.mark.parametrize(
    "env_text, words",
    [
        ("kind: room\ngrid: [3, 3]\n", "did you mean `rooms`?"),
        ("kind: rooms\ngrid: [3, 3]\nblocked_doors: [[[0, 0], [2, 2]]]\n", "not adjacent"),
        ("kind: rooms\ngrid: [3, 3]\nstart_room: [5, 0]\n", "outside the 3 x 3 grid"),
        ("kind: rooms\ngird: [3, 3]\n", "did you mean `grid`?"),
        ("kind: rooms\n", "missing required key `grid`"),
    ],
)
def test_env_file_errors(tmp_path, env_text, words):
    from dirl_cli.task.config import load_env_file

    p = write(tmp_path, env_text, "env.yaml")
    with pytest.raises(ConfigError) as info:
        load_env_file(p)
    assert str(info.value).startswith(str(p) + ":") and words in str(info.value)


def test_cli_check_reports_and_exits_1(tmp_path):
    p = write(tmp_path, task_text(spec="reach(2, 0); reach(0, 9)"))
    r = dirl("check", p)
    assert r.returncode == 1
    assert "outside the 3 x 3 grid" in r.stderr and "Traceback" not in r.stderr
    assert f"{p}:2:" in r.stderr


def test_cli_check_spectrl_needs_no_env(tmp_path):
    p = write(
        tmp_path,
        "# Figure 1\n((reach(2,0) ensuring avoid(1,0)) or reach(0,2)); reach(2,2)\n",
        "f.spectrl",
    )
    r = dirl("check", p)
    assert r.returncode == 0 and "4 vertices, 4 edges" in r.stdout
    bad = write(tmp_path, "reach(2,0) ;\n", "bad.spectrl")
    r = dirl("graph", bad, "--dot")
    assert r.returncode == 1 and f"{bad}:1:13:" in r.stderr and "Traceback" not in r.stderr


def test_cli_usage_errors_exit_2():
    r = dirl("graph", "specs/rooms9/phi5.yaml", "--frmat", "json")
    assert r.returncode == 1 and "Traceback" not in r.stderr and "--frmat" in r.stderr
    r = dirl("graph", "specs/rooms9/phi5.yaml", "--format", "xml")
    assert r.returncode == 1 and "--format" in r.stderr
    r = dirl("frobnicate")
    assert r.returncode == 1
    r = dirl("train", "specs/rooms9/phi5.yaml", "--resume", "runs/x")  # conflicting options
    assert r.returncode == 1 and "--resume takes the run directory alone" in r.stderr
    r = dirl("eval")  # a missing argument
    assert r.returncode == 1 and "Traceback" not in r.stderr


def test_cli_graph_json_and_dot(tmp_path):
    import json

    r = dirl("graph", "specs/rooms9/phi5.yaml", "--format", "json")
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    assert data["initial"] == 0 and data["finals"] == [3] and len(data["edges"]) == 4
    assert set(data["edges"][0]) >= {"src", "dst", "target", "safety"}
    out = tmp_path / "g.dot"
    r = dirl("graph", "specs/rooms9/phi5.yaml", "--dot", "-o", out)
    assert r.returncode == 0 and out.read_text().startswith('digraph "rooms9-phi5"')


def test_every_shipped_file_checks():
    files = sorted(
        str(p.relative_to(ROOT)) for p in [*ROOT.glob("specs/**/*.yaml"), *ROOT.glob("envs/*.yaml")]
    )
    assert len(files) >= 19
    r = dirl("check", *files)
    assert r.returncode == 0, r.stderr


@pytest.mark.parametrize(
    "train, words",
    [
        ("{algo: td3, td3: {n_envs: 0}}", "`n_envs` must be at least 1"),
        ("{algo: td3, td3: {train_every: 0}}", "`train_every` must be at least 1"),
        ("{algo: td3, td3: {gamma: 1.5}}", "`gamma` must be in [0, 1]"),
        ("{ars: {directions: 0}}", "`directions` must be at least 1"),
        ("{ars: {top: 40}}", "cannot exceed `directions`"),
        ("{ars: {stop_success: 1.5}}", "`stop_success` must be in (0, 1]"),
        ("{ars: {hidden: [0]}}", "each value of `hidden` must be at least 1"),
        ("{ars: {hidden: []}}", "`hidden` needs at least 1 item"),
    ],
)
def test_learner_settings_that_cannot_work_are_refused(tmp_path, train, words):
    p = write(tmp_path, task_text(extra=f"train: {train}\n"))
    with pytest.raises(ConfigError) as info:
        load_task(p)
    assert str(info.value).startswith(f"{p}:3:") and words in str(info.value)


@pytest.mark.parametrize(
    "env_text, words",
    [
        ("kind: [rooms]\n", "`kind` must be a name"),
        ("kind: rooms\ngrid: [3, 3]\nroom_size: .inf\n", "finite"),
        ("kind: rooms\ngrid: [1000, 1000]\n", "too large"),
    ],
)
def test_env_values_that_cannot_work(tmp_path, env_text, words):
    from dirl_cli.task.config import load_env_file

    with pytest.raises(ConfigError, match=words):
        load_env_file(write(tmp_path, env_text, "env.yaml"))


def test_binary_spec_file_and_unwritable_outputs(tmp_path):
    (tmp_path / "bin.spectrl").write_bytes(bytes(range(256)))
    p = write(tmp_path, f"env: {ENVS / 'rooms9.yaml'}\nspec_file: bin.spectrl\n")
    r = dirl("check", p)
    assert r.returncode == 1 and "not UTF-8" in r.stderr and "Traceback" not in r.stderr
    r = dirl("train", "specs/rooms9/phi1.yaml", "--out", "README.md/run")
    assert r.returncode == 1 and "Traceback" not in r.stderr and "README.md" in r.stderr
    r = dirl("graph", "specs/rooms9/phi5.yaml", "--dot", "-o", "README.md/g.dot")
    assert r.returncode == 1 and "Traceback" not in r.stderr


def test_user_text_is_not_rich_markup(tmp_path):
    p = write(tmp_path, task_text(extra='name: "odd[/x] [bold]name"\n'))
    r = dirl("check", p)
    assert r.returncode == 0, r.stderr
