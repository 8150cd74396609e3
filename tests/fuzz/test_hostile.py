"""The hostile inputs issue 9 names, one by one, through the real `dirl` entry point: each a
located, sanitised error (exit 1) within a bounded time, or accepted where it is valid."""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Annotated

import pytest

from dirl_cli.core.errors import ConfigError, sanitize
from dirl_cli.files import yamlio
from dirl_cli.files.dataclass_yaml import Len, Range, fill
from tests.fuzz import runner

TASK = "env: rooms9\nspec: reach(2, 0); reach(0, 0)\n"
ROOMS = "kind: rooms\ngrid: [3, 3]\n"


def check(tmp_path: Path, text: str, name: str = "task.yaml") -> tuple[int | None, str, str]:
    cases = runner.workspace(tmp_path)
    p = cases / name
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_bytes(text.encode("utf-8", "surrogatepass"))
    code, out, err, problem = runner.run_cli(["check", str(p)])
    assert not problem, problem
    return code, out, err


def laughs(width: int, depth: int) -> str:
    lines = ["a0: &a0 [x, x]"] + [
        f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * width) + "]" for i in range(1, depth)
    ]
    return "\n".join(lines) + "\n"


CASES = [
    ("recursive mapping", TASK + "train: &a {ars: *a}\n", "(recursive)"),
    ("recursive list", ROOMS.replace("[3, 3]", "&a [1, *a]"), "(recursive)"),
    ("billion laughs", laughs(10, 9) + TASK, "expands to more than 1,000,000 values"),
    ("1000 [", "a: " + "[" * 1000 + "]" * 1000, "nest"),
    ("100 [", "a: " + "[" * 100 + "]" * 100, "nested more than 64 levels deep"),
    ("100k [", "[" * 100_000, "nesting depth"),
    ("5000-digit int", TASK + "seed: " + "9" * 5000 + "\n", "a number of 5000 characters"),
    ("!!int 'x'", TASK + "seed: !!int 'x'\n", "cannot read 'x' as `!!int`"),
    ("!!timestamp junk", TASK + "seed: !!timestamp 'junk'\n", "as `!!timestamp`"),
    ("python tag", TASK + "seed: !!python/object/apply:os.system ['true']\n", "not supported"),
    (
        "400-digit float",
        TASK + "train: {violation_penalty: " + "9" * 400 + "}\n",
        "`violation_penalty` is too large for a number (400 digits)",
    ),
    ("NaN penalty", TASK + "train: {violation_penalty: .nan}\n", "must be a finite number"),
    ("inf penalty", TASK + "train: {violation_penalty: -.inf}\n", "must be a finite number"),
    ("negative min_std", TASK + "train: {ars: {min_std: -1.0}}\n", "`min_std` must be in [0,"),
    ("NaN min_std", TASK + "train: {ars: {min_std: .nan}}\n", "finite"),
    ("NaN obs_std_floor", TASK + "train: {algo: td3, td3: {obs_std_floor: .nan}}\n", "finite"),
    (
        "zero obs_std_floor",
        TASK + "train: {algo: td3, td3: {obs_std_floor: 0.0}}\n",
        "`obs_std_floor` must be in (0,",
    ),
    ("horizon 1.0e+12", TASK + "eval: {horizon: 1.0e+12}\n", "`horizon` must be at most 100,000"),
    ("horizon 1e12", TASK + "eval: {horizon: 1e12}\n", "expected an integer, got the string"),
    (
        "hidden 9999999",
        TASK + "train: {ars: {hidden: [9999999, 9999999]}}\n",
        "at most 4096, got 9,999,999 (a 4096 x 4096 float64 layer is 128 MiB",
    ),
    (
        "hidden memory",
        TASK + "train: {ars: {directions: 1000, top: 10, hidden: [4096, 4096]}}\n",
        "GiB for the perturbed weights",
    ),
    ("buffer", TASK + "train: {algo: td3, td3: {buffer_size: 100000000000}}\n", "2.2 GB"),
    ("eval states", TASK + "eval: {episodes: 1000000, horizon: 100000}\n", "states; at most"),
    (
        "ARS states",
        TASK + "train: {steps_per_edge: 100000, ars: {directions: 10000}}\n",
        "states per ARS iteration",
    ),
    ("NUL env", 'env: "rooms\\0nine"\nspec: reach(1, 0)\n', "cannot contain a NUL"),
    ("NUL spec_file", 'env: rooms9\nspec_file: "a\\0b"\n', "cannot contain a NUL"),
    ("surrogate env", 'env: "\\udcff.yaml"\nspec: reach(1, 0)\n', "invalid Unicode"),
    (
        "alias bomb",
        TASK.replace("reach(2, 0); reach(0, 0)", "p30")
        + "predicates: {p0: 'reach(1, 0)'"
        + "".join(f', p{i}: "p{i - 1} & p{i - 1}"' for i in range(1, 31))
        + "}\n",
        "expands to more than 10,000 predicate nodes",
    ),
    ("alias cycle", TASK + 'predicates: {a: "b", b: "reach(1, 0) & a"}\n', "refers to itself"),
    (
        "merge bomb",
        ROOMS
        + "".join(
            f"m{i}: &m{i} {{<<: [" + ", ".join([f"*m{i - 1}"] * 8) + f"], k{i}: 1}}\n"
            for i in range(1, 12)
        ).replace("m1: &m1 {<<: [*m0", "m0: &m0 {x: 1}\nm1: &m1 {<<: [*m0", 1),
        "expands to more than",
    ),
]


@pytest.mark.parametrize("text, words", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_hostile_input_is_a_located_error(tmp_path, text, words):
    t0 = time.process_time()
    code, _, err = check(tmp_path, text)
    assert time.process_time() - t0 < 10
    assert code == 1, err
    assert words in err, err
    assert err.startswith("error: ") and "task.yaml:" in err.splitlines()[0], err


def test_symlink_loop(tmp_path):
    cases = runner.workspace(tmp_path)
    (cases / "envs").mkdir()
    (cases / "envs" / "a.yaml").symlink_to("b.yaml")
    (cases / "envs" / "b.yaml").symlink_to("a.yaml")
    p = cases / "task.yaml"
    p.write_text("env: envs/a.yaml\nspec: reach(1, 0)\n")
    code, _, err, problem = runner.run_cli(["check", str(p)])
    assert (code, problem) == (1, "")
    assert err.startswith(f"error: {p}:1:6: `") and "a.yaml` is a symlink loop" in err


def test_a_long_alias_chain_is_accepted(tmp_path):
    chain = ", ".join(f'p{i}: "p{i - 1}"' for i in range(1, 500))
    code, out, err = check(
        tmp_path, 'env: rooms9\nspec: p499\npredicates: {p0: "reach(1, 0)", ' + chain + "}\n"
    )
    assert code == 0, err
    assert "2 vertices, 1 edge" in out


def test_escape_sequences_are_never_echoed(tmp_path):
    code, out, err = check(tmp_path, 'env: rooms9\nspec: "reach(1, 0) \\e[2J\\e[31m \\u202e"\n')
    assert code == 1 and "\x1b" not in err + out and "\u202e" not in err
    assert "\\x1b" in err


def test_a_large_doors_list_is_parsed_once(tmp_path, monkeypatch):
    doors = "".join(f"  - [[{i % 90}, {i % 7}], [{i % 90}, {i % 7 + 1}]]\n" for i in range(110_000))
    text = "kind: rooms\ngrid: [100, 100]\nblocked_doors:\n" + doors
    assert len(text) > 2_300_000
    cases = runner.workspace(tmp_path)
    env = cases / "envs" / "big.yaml"
    env.parent.mkdir()
    env.write_text(text)
    task = cases / "task.yaml"
    task.write_text(TASK)
    calls = []
    build = yamlio._Builder.build
    monkeypatch.setattr(yamlio._Builder, "build", lambda self: calls.append(1) or build(self))
    t0 = time.process_time()
    code, _, err, problem = runner.run_cli(["check", str(env)])
    assert not problem and code == 1 and "items; at most 20,000" in err, err
    assert len(calls) == 1
    assert time.process_time() - t0 < 20
    code, _, err, problem = runner.run_cli(["check", str(task)])
    assert (code, problem) == (0, "") and len(calls) == 3  # the task file, then its env file


def test_a_file_over_the_size_limit_is_refused_unread(tmp_path):
    code, _, err = check(tmp_path, TASK + "#" * yamlio.MAX_BYTES)
    assert code == 1 and "too large for a YAML file (more than 4 MiB)" in err


def test_deep_manifest_is_a_clean_error(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "manifest.json").write_text("[" * 100_000)
    for cmd in (
        ["eval", str(run)],
        ["export", str(run)],
        ["graph", str(run)],
        ["train", "--resume", str(run)],
    ):
        code, _, err, problem = runner.run_cli(cmd)
        assert not problem, (cmd, problem)
        assert code == 1 and "manifest.json:1:65: corrupted manifest (nested more than 64" in err


# ------------------------------------------------------------ the declarative bounds


@dataclasses.dataclass
class _Toy:
    n: Annotated[int, Range(1, 10, why="ten is plenty")] = 1
    p: Annotated[float, Range(0.0, 1.0, open_lo=True)] | None = 0.5
    widths: Annotated[tuple[Annotated[int, Range(1, 8)], ...], Len(1, 3)] = (1,)


def _fill(text: str):
    return fill(_Toy, yamlio.load_yaml("toy.yaml", text).data, yamlio.load_yaml("toy.yaml", text))


@pytest.mark.parametrize(
    "text, message",
    [
        ("n: 11", "toy.yaml:1:4: `n` must be at most 10, got 11 (ten is plenty)"),
        ("n: 0", "toy.yaml:1:4: `n` must be at least 1, got 0"),
        ("p: 0.0", "toy.yaml:1:4: `p` must be in (0, 1], got 0"),
        ("p: .nan", "toy.yaml:1:4: `p` must be a finite number, got nan"),
        ("widths: [1, 9]", "toy.yaml:1:13: each value of `widths` must be at most 8, got 9"),
        ("widths: [1, 1, 1, 1]", "toy.yaml:1:9: `widths` has 4 items; at most 3 are allowed"),
        ("n: " + "9" * 30, "`n` must be at most 10, got a 30-digit integer"),
    ],
)
def test_range_and_len_bounds(text, message):
    with pytest.raises(ConfigError) as info:
        _fill(text)
    assert message in str(info.value), str(info.value)


def test_bounds_keep_valid_values():
    assert _fill("n: 10\np: 1.0\nwidths: [8, 8, 8]") == _Toy(10, 1.0, (8, 8, 8))
    assert _fill("p: null") == _Toy(p=None)


def test_a_programming_error_in_a_union_is_not_an_expected_type():
    @dataclasses.dataclass
    class Broken:
        x: int | set[int] = 0  # an unsupported type: a bug, not a user error

    loc = yamlio.load_yaml("b.yaml", "x: [1]")
    with pytest.raises(TypeError, match="unsupported field type"):
        fill(Broken, loc.data, loc)


def test_sanitize_is_idempotent_and_keeps_text():
    assert sanitize("a\x1b[31mb\nc\u202e") == "a\\x1b[31mb\nc\\u202e"
    assert sanitize(sanitize("\x07\x9b\ud800")) == sanitize("\x07\x9b\ud800")


# ------------------------------------------------------------ the loader itself


def test_aliases_and_merge_keys_keep_yaml_semantics_and_positions():
    loc = yamlio.load_yaml("m.yaml", "b: &b {x: 1, y: [2, 3]}\nc: {<<: *b, x: 5}\nd: *b\n")
    assert loc.data == {"b": {"x": 1, "y": [2, 3]}, "c": {"x": 5, "y": [2, 3]}, "d": loc.data["b"]}
    assert loc.where("c", "x") == (2, 16)  # the explicit key wins
    assert loc.where("c", "y", 1) == (1, 21)  # merged: where the anchor wrote it
    assert loc.where("d") == (3, 4)  # an alias's own position is where it is used
    assert loc.where("d", "x", key=True) == (1, 8)
    assert loc.where("nothing", "here") == (1, 1)


@pytest.mark.parametrize(
    "text, words",
    [
        ("a: [<<]", "1:5: `<<` (a merge key) can only be a mapping key"),
        ("a: {<<: 3}", "a merge key `<<` takes a mapping"),
        ("? [1]\n: 2", "1:3: a mapping key must be a plain value"),
        ("a: 1\n---\nb: 2", "2:1: a file holds one YAML document"),
        ("a: *q", "1:4: alias `*q` has no anchor"),
        ("a: !!set {x}", "1:4: the YAML tag `!!set` is not supported"),
        ("a: 1" + ":5" * 600, "1:4: a number of 1201 characters (at most 1000)"),
    ],
)
def test_loader_refusals_are_located(text, words):
    with pytest.raises(ConfigError) as info:
        yamlio.load_yaml("l.yaml", text)
    assert words in str(info.value), str(info.value)


def _right_nested(levels: int) -> str:
    return "achieve a" + " ; (achieve a" * levels + ")" * levels


SPEC_CASES = [
    ("right-nested 250", _right_nested(250), "nests more than 100 levels deep"),
    ("right-nested 1000", _right_nested(1000), "nests more than 100 levels deep"),
    ("right-nested 5000", _right_nested(5000), "nests more than 100 levels deep"),
    ("negations 5000", "!" * 5000 + "a", "nests more than 100 levels deep"),
    ("sequence of 150", "; ".join(["achieve a"] * 150), "nests more than 100 levels deep"),
    ("60k tokens", "achieve (" + " | ".join(["a"] * 30_000) + ")", "more than 50,000 names"),
    ("200 KiB", "achieve a\n" + "# padding\n" * 20_000, "longer than 131,072 characters"),
    ("parentheses 30000", "(" * 30_000 + "a" + ")" * 30_000, "more than 50,000 names"),
]


@pytest.mark.parametrize("text, words", [c[1:] for c in SPEC_CASES], ids=[c[0] for c in SPEC_CASES])
@pytest.mark.parametrize(
    "command", [["check"], ["graph"], ["graph", "--rm"], ["show", "T"], ["check", "T"]]
)
def test_spec_limits_hold_on_every_entry(tmp_path, text, words, command):
    """The spec limits hold for a bare .spectrl file through every command that reads one,
    and for a task file's `spec_file`: a located one-line error, never lark's or Python's
    recursion (T: the task file naming the .spectrl file)."""
    cases = runner.workspace(tmp_path)
    p = cases / "x.spectrl"
    p.write_text(text)
    (cases / "t.yaml").write_text("env: rooms9\nspec_file: x.spectrl\n")
    args = [str(cases / "t.yaml") if a == "T" else a for a in command]
    t0 = time.process_time()
    code, _, err, problem = runner.run_cli([*args] if "T" in command else [*args, str(p)])
    assert time.process_time() - t0 < 10
    assert (code, problem) == (1, ""), err
    assert err.startswith(f"error: {p}:") and words in err.splitlines()[0], err


def test_spec_limits_hold_in_task_files(tmp_path):
    code, _, err = check(tmp_path, f'env: rooms9\nspec: "{_right_nested(300)}"\n')
    assert code == 1 and "task.yaml:2:" in err and "nests more than 100 levels" in err, err
    ok = _right_nested(45).replace("achieve a", "achieve reach(1, 0)")
    code, _, err = check(tmp_path, f'env: rooms9\nspec: "{ok}"\n')
    assert code == 0, err
