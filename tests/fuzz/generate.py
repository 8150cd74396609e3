"""Hostile inputs for the loading layer, one per seed, deterministic.

``case(seed)`` returns a :class:`Case`: the files to write (relative paths -> text) and
the one to hand to ``dirl check`` (or the command line to run). The classes (chosen by
``seed % len(CLASSES)``) are the ones the fuzzing audit of issue 9 broke the loader with:
token soups, mutations of every shipped file in ``specs/`` and ``envs/``, alias bombs, deep
nesting, adversarial numbers and bad paths; and issue 19's: specs that stress the
reward-machine compiler, deep and large bare ``.spectrl`` files, foreign ``dirl compare``
folders and ``dirl compare``/``dirl sweep`` argument vectors. No generated file names a
Python module other than the shipped example's.
"""

from __future__ import annotations

import random
from dataclasses import dataclass, field, fields
from pathlib import Path
from types import UnionType
from typing import Annotated, Union, get_args, get_origin, get_type_hints

from dirl_cli.core.limits import MAX_SEED
from dirl_cli.core.registry import LEARNERS
from dirl_cli.files.dataclass_yaml import Len, Range
from dirl_cli.task.config import TASK_KEYS

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = sorted(
    p.relative_to(ROOT).as_posix()
    for p in [
        *ROOT.glob("specs/**/*.yaml"),
        *ROOT.glob("specs/**/*.spectrl"),
        *ROOT.glob("envs/*.yaml"),
    ]
)


@dataclass
class Case:
    kind: str
    target: str  # relative path of the file `dirl check` gets
    files: dict[str, str] = field(default_factory=dict)
    links: dict[str, str] = field(default_factory=dict)  # symlink name -> what it points to
    args: list[str] | None = None
    """The command line (``{target}``: the target's path, ``{dir}``: the case's folder);
    None: ``dirl check {target}``."""


def _read(rel: str) -> str:
    return (ROOT / rel).read_text(encoding="utf-8")


# ---------------------------------------------------------------- vocabularies

NUMBERS = [
    ".nan",
    ".NaN",
    ".inf",
    "-.inf",
    "+.inf",
    "1.0e308",
    "1.0e+309",
    "-1.0e+309",
    "9" * 400,
    "-" + "9" * 400,
    "9" * 999,
    "9" * 1001,
    "0x" + "f" * 300,
    "0o777",
    "0b1011",
    "1_000_000",
    "190:20:30",
    "1" + ":59" * 300,
    "-0",
    "0",
    "-1",
    "1",
    "2",
    "1.0e-320",
    "2147483648",
    "9223372036854775808",
    "-9223372036854775809",
    "!!int 'x'",
    "!!float 'y'",
    "!!int '1.5'",
    "!!timestamp 'junk'",
    "!!timestamp '2001-13-45'",
    "!!binary '@@@'",
    "!!bool 'maybe'",
    "!!null 'x'",
    "!!str 3",
    "true",
    "~",
    "'1'",
    "[]",
    "{}",
    "1.5",
    "0.5",
    "1e12",
    "1.0e12",
    "4096",
    "4097",
    "100000",
    "100001",
    "10000000000",
    "1.0e+100",
    "0.0",
    "-0.5",
    "[1, 2]",
    "!!float '.nan'",
    "!!python/object/apply:os.system ['true']",
    "!!set {a: null}",
    "!!omap [a: 1]",
    "&n 3",
    "*undefined",
]
FILE_KEYS = [  # the task file's and the env files' keys; the settings' names come from SETTINGS
    *TASK_KEYS,
    "kind",
    "grid",
    "blocked_doors",
    "start_room",
    "room_size",
    "wall",
    "door",
    "obstacles",
    "goals",
    "goal_eps",
    "max_episode_steps",
    "<<",
]
SPEC_TOKENS = [
    "reach",
    "avoid",
    "ObjAt",
    "near",
    "away",
    "slow",
    "(",
    ")",
    ",",
    ";",
    "or",
    "ensuring",
    "achieve",
    "&",
    "|",
    "!",
    "not",
    "true",
    "false",
    "0",
    "1",
    "2",
    "-1",
    "1e999",
    "0.5",
    "p0",
    "p1",
    "top_left",
    "\\",
    '"',
    "'",
    "#",
    "\n",
    " ",
]
YAML_TOKENS = [
    "{",
    "}",
    "[",
    "]",
    ":",
    ": ",
    "- ",
    ",",
    "\n",
    "\n  ",
    "\n    ",
    "&a ",
    "*a",
    "&b ",
    "*b",
    "? ",
    "!!int ",
    "!!str ",
    "!!map ",
    "!!seq ",
    "---\n",
    "...\n",
    "|\n  ",
    ">\n  ",
    '"',
    "'",
    "#",
    "%YAML 1.1\n",
    "%TAG ! tag:x,2000:\n",
    "\t",
    "\\",
    "\x00",
    "\x1b[31m",
    "\u202e",
    "\ufeff",
    "\ud7ff",
    "é",
    "\x85",
    "\r",
    "\u2028",
]
ENV_NAMES = ["rooms9", "rooms16-open", "rooms16-blocked", "fetch", "pointmass"]


def _marks(tp) -> tuple[type | None, Range | None, Len | None, Range | None]:
    """A field's type, declared bounds and base type: (base, Range, Len, the items' Range)."""
    base = rng = size = item = None
    for t in [tp, *(get_args(tp) if get_origin(tp) in (Union, UnionType) else ())]:
        inner, marks = (get_args(t)[0], get_args(t)[1:]) if get_origin(t) is Annotated else (t, ())
        base = base or (inner if inner in (int, float) else None)
        rng = rng or next((m for m in marks if isinstance(m, Range)), None)
        size = size or next((m for m in marks if isinstance(m, Len)), None)
        if get_origin(inner) is tuple and get_args(inner):
            item = _marks(get_args(inner)[0])[1]
    return base, rng, size, item


def _yaml_number(x: float) -> str:
    """``x`` as YAML 1.1 reads it back as a number (a float needs a dot before its `e`)."""
    if isinstance(x, int):
        return str(x)
    mant, e, exp = repr(float(x)).partition("e")
    return (mant if "." in mant else mant + ".0") + e + exp


def _edges(rng: Range | None, base: type | None) -> list[str]:
    """Values at and just beyond the bounds of ``rng`` (a float field: also a hair beyond)."""
    out: list[str] = []
    for bound, step in ((rng.lo, -1), (rng.hi, 1)) if rng is not None else ():
        if bound is not None:
            out += [_yaml_number(bound), _yaml_number(bound + step)]
            if base is float:
                out.append(_yaml_number(float(bound) + step * max(1.0, abs(bound)) * 1e-12))
    return out


def _values(tp) -> list[str]:
    """Hostile values of one setting: the shared numbers, and its declared bounds' edges."""
    base, rng, size, item = _marks(tp)
    if size is None:
        return NUMBERS + _edges(rng, base)
    ok = _yaml_number(item.lo if item is not None and item.lo is not None else 1)
    counts = (size.lo - 1, size.lo, size.hi or 0, (size.hi or 0) + 1)
    lists = ["[" + ", ".join([ok] * n) + "]" for n in counts if n >= 0]
    return [f"[{v}]" for v in NUMBERS + _edges(item, int)] + lists


def _train_sections() -> dict[str, type]:
    """``train``, ``eval`` and every learner's and method's ``train.<name>``, as classes."""
    from dirl_cli.core.registry import LEARNERS, METHODS
    from dirl_cli.task.config import EvalConfig, TrainConfig

    out: dict[str, type] = {"train": TrainConfig, "eval": EvalConfig}
    out.update({f"train.{n}": e.config_class() for n, e in LEARNERS.items()})
    out.update({f"train.{n}": e.config_class() for n, e in METHODS.items() if e.config})
    return out


def _settings() -> list[tuple[str, str, list[str]]]:
    """(section, key, hostile values) of every field of the task file's config classes, so
    that a new field is fuzzed without being listed here."""
    out = [("", "seed", [*NUMBERS, str(MAX_SEED), str(MAX_SEED + 1)])]
    for section, cls in _train_sections().items():
        hints = get_type_hints(cls, include_extras=True)
        out += [(section, f.name, _values(hints[f.name])) for f in fields(cls) if f.init]
    return out


SETTINGS = _settings()
KEYS = FILE_KEYS + sorted(
    {n for sec, key, _ in SETTINGS for n in (key, sec.rpartition(".")[2]) if n} - set(FILE_KEYS)
)


ROOMS_FIELDS = ["room_size", "wall", "door", "grid", "start_room", "obstacles", "blocked_doors"]


def _task(env: str, spec: str, extra: str = "") -> str:
    return f"env: {env}\nspec: {spec!r}\n{extra}"


# ---------------------------------------------------------------- the classes


def token_soup(r: random.Random) -> Case:
    if r.random() < 0.5:  # a YAML-shaped soup
        parts = []
        for _ in range(r.randint(1, 60)):
            x = r.random()
            if x < 0.35:
                parts.append(r.choice(KEYS))
            elif x < 0.55:
                parts.append(r.choice(NUMBERS))
            elif x < 0.65:
                parts.append(" ".join(r.choices(SPEC_TOKENS, k=r.randint(1, 8))))
            else:
                parts.append(r.choice(YAML_TOKENS))
        text = "".join(parts)
        if r.random() < 0.5:
            text = f"env: {r.choice(ENV_NAMES)}\n" + text
        return Case("token_soup", "soup.yaml", {"soup.yaml": text})
    spec = " ".join(r.choices(SPEC_TOKENS, k=r.randint(1, 40)))
    if r.random() < 0.5:
        return Case("token_soup", "soup.spectrl", {"soup.spectrl": spec})
    return Case("token_soup", "soup.yaml", {"soup.yaml": _task(r.choice(ENV_NAMES), spec)})


def _mutate(text: str, r: random.Random) -> str:
    for _ in range(r.randint(1, 6)):
        n = len(text)
        i = r.randrange(n + 1)
        j = min(n, i + r.randint(0, 40))
        op = r.randrange(9)
        if op == 0:  # delete a span
            text = text[:i] + text[j:]
        elif op == 1:  # duplicate a span
            text = text[:j] + text[i:j] + text[j:]
        elif op == 2:
            text = text[:i] + r.choice(YAML_TOKENS) + text[i:]
        elif op == 3:
            text = text[:i] + r.choice(NUMBERS) + text[j:]
        elif op == 4:
            text = text[:i] + r.choice(SPEC_TOKENS) + text[i:]
        elif op == 5:  # swap two lines
            lines = text.split("\n")
            a, b = r.randrange(len(lines)), r.randrange(len(lines))
            lines[a], lines[b] = lines[b], lines[a]
            text = "\n".join(lines)
        elif op == 6:
            text = text[: r.randrange(n + 1)]  # truncate
        elif op == 7 and n:  # flip a character
            text = text[:i] + chr(r.randrange(0x20, 0x7F)) + text[i + 1 :]
        else:  # a number in the file replaced by an adversarial one
            import re

            nums = list(re.finditer(r"-?\d+(\.\d+)?", text))
            if nums:
                m = r.choice(nums)
                text = text[: m.start()] + r.choice(NUMBERS) + text[m.end() :]
    return text


def mutation(r: random.Random) -> Case:
    rel = r.choice(SHIPPED)
    text = _mutate(_read(rel), r)
    if rel.startswith("envs/"):
        if r.random() < 0.5:  # checked on its own
            return Case("mutation", "envs/mutant.yaml", {"envs/mutant.yaml": text})
        task = _task("envs/mutant.yaml", "reach(1, 0)")  # or through a task file
        return Case("mutation", "task.yaml", {"envs/mutant.yaml": text, "task.yaml": task})
    name = "mutant" + Path(rel).suffix
    return Case("mutation", name, {name: text})


def alias_bomb(r: random.Random) -> Case:
    k = r.randrange(6)
    width, depth = r.randint(2, 12), r.randint(3, 30)
    if k == 0:  # billion laughs: a 2-element list doubled `width` times per level
        anchors = ["[x, y]"] + [
            "[" + ", ".join([f"*a{i - 1}"] * width) + "]" for i in range(1, depth)
        ]
        defs = "".join(f"  - &a{i} {v}\n" for i, v in enumerate(anchors))
        use = r.choice(["description", "hidden", "eval", "predicates", "seed"])
        inner = f"*a{depth - 1}"
        if use == "hidden":
            text = _task("rooms9", "reach(1, 0)", f"train: {{ars: {{hidden: {inner}}}}}\n")
        else:
            text = _task("rooms9", "reach(1, 0)", f"{use}: {inner}\n")
        text = "name: x\nx_defs:\n" + defs + text if r.random() < 0.5 else "defs:\n" + defs
    elif k == 1:  # recursive aliases
        text = r.choice(
            [
                _task("rooms9", "reach(1, 0)") + "train: &a {ars: *a}\n",
                "kind: rooms\ngrid: &a [1, *a]\n",
                _task("rooms9", "reach(1, 0)") + "predicates: &p {q: *p}\n",
                "kind: rooms\ngrid: [3, 3]\nobstacles: &o [[0, 0], *o]\n",
            ]
        )
    elif k == 2:  # predicate alias bombs
        preds = ['p0: "reach(1, 0)"'] + [
            f'p{i}: "' + " & ".join([f"p{i - 1}"] * min(width, 4)) + '"' for i in range(1, depth)
        ]
        text = _task("rooms9", f"p{depth - 1}") + "predicates: {" + ", ".join(preds) + "}\n"
    elif k == 3:  # long alias chains (predicates and YAML)
        n = r.randint(100, 2000)
        preds = ['p0: "reach(1, 0)"'] + [f'p{i}: "p{i - 1}"' for i in range(1, n)]
        if r.random() < 0.3:
            preds[0] = f'p0: "p{n - 1}"'  # a cycle
        text = _task("rooms9", f"p{n - 1}") + "predicates: {" + ", ".join(preds) + "}\n"
    elif k == 4:  # merge-key bomb
        lines = ["m0: &m0 {x: 1}"] + [
            f"m{i}: &m{i} {{<<: [" + ", ".join([f"*m{i - 1}"] * width) + f"], k{i}: {i}}}"
            for i in range(1, depth)
        ]
        text = "kind: rooms\ngrid: [3, 3]\n" + "\n".join(lines).replace("m0:", "d0:", 1) + "\n"
    else:  # an alias expanding into a numeric field
        text = _task("rooms9", "reach(1, 0)") + (
            "seed: &s " + r.choice(NUMBERS) + "\neval: {episodes: *s, horizon: *s}\n"
        )
    return Case("alias_bomb", "bomb.yaml", {"bomb.yaml": text})


def deep_nesting(r: random.Random) -> Case:
    n = r.choice([50, 63, 64, 65, 100, 1000, 10_000, 100_000])
    k = r.randrange(6)
    if k == 0:
        text = "a: " + "[" * n + "]" * (n if r.random() < 0.5 else 0)
    elif k == 1:
        text = "a: " + "{b: " * n + "1" + "}" * n
    elif k == 2:  # block mappings, indented
        text = "".join("  " * i + f"k{i}:\n" for i in range(min(n, 3000))) + "  " * n + "v\n"
    elif k == 3:  # deeply parenthesised spec
        m = min(n, 5000)
        text = _task("rooms9", "(" * m + "reach(1, 0)" + ")" * m)
    elif k == 4:  # a long conjunction
        m = min(n, 5000)
        text = _task("rooms9", "achieve (" + " & ".join(["reach(1, 0)"] * m) + ")")
    else:  # long sequence of subtasks
        m = min(n, 3000)
        text = _task("rooms9", "; ".join(["reach(1, 0)", "reach(0, 0)"] * m))
    return Case("deep_nesting", "deep.yaml", {"deep.yaml": text})


def _task_turn(turn: int) -> int:
    """How many task-file cases come before the adversarial case of ``turn`` (3 of every 10
    write an env file), so that consecutive task-file cases walk through every setting."""
    return turn // 10 * 7 + turn % 10 - 3


def adversarial_number(r: random.Random, turn: int = 0) -> Case:
    """A hostile number in an env file (3 of every 10 turns) or in one task-file setting,
    the next of :data:`SETTINGS` each turn."""
    if turn % 10 < 3:  # in an env file
        base = _read("envs/rooms9.yaml") if r.random() < 0.7 else _read("envs/fetch.yaml")
        key = r.choice(ROOMS_FIELDS if "kind: rooms" in base else ["max_episode_steps"])
        val = r.choice(NUMBERS)
        if key == "door":
            val = f"[{val}, {r.choice(NUMBERS)}]"
        elif key in ("grid", "start_room"):
            val = f"[{val}, 3]"
        elif key in ("obstacles", "blocked_doors"):
            val = f"[[{val}, 0]]" if key == "obstacles" else f"[[[0, 0], [{val}, 0]]]"
        text = base + f"\n{key}: {val}\n"
        if "kind: fetch" in base and r.random() < 0.6:
            g = ", ".join(r.choice(NUMBERS) for _ in range(3))
            text = (
                base.split("goals:")[0]
                + f"goals: {{g: [{g}]}}\ngoal_eps: {{g: {r.choice(NUMBERS)}}}\n"
            )
        return Case("adversarial_number", "envs/num.yaml", {"envs/num.yaml": text})
    section, key, values = SETTINGS[_task_turn(turn) % len(SETTINGS)]
    val = r.choice(values)
    if section in ("", "train", "eval"):
        extra = f"{key}: {val}\n" if not section else f"{section}:\n  {key}: {val}\n"
    else:  # a learner's or a method's section, chosen so that it is the one read
        name = section.removeprefix("train.")
        chooser = "algo" if name in LEARNERS else "method"
        extra = f"train:\n  {chooser}: {name}\n  {name}:\n    {key}: {val}\n"
    spec = r.choice(["reach(1, 0)", "reach(2, 0); reach(2, 2)", f"reach({r.choice(NUMBERS)}, 0)"])
    return Case("adversarial_number", "num.yaml", {"num.yaml": _task("rooms9", spec, extra)})


def bad_path(r: random.Random) -> Case:
    k = r.randrange(8)
    links: dict[str, str] = {}
    key = r.choice(["env", "spec_file"])
    if k == 0:
        val = '"rooms\\0nine"'
    elif k == 1:
        val = r.choice(['"rooms\\ud800"', '"\\udcff.yaml"', '"a/\\udc80/b.spectrl"'])
    elif k == 2:  # a symlink loop
        links = {"envs/loop1.yaml": "loop2.yaml", "envs/loop2.yaml": "loop1.yaml"}
        val = "envs/loop1.yaml" if key == "env" else "envs/loop2.yaml"
    elif k == 3:
        val = r.choice(["/", ".", "..", "envs", "/dev/null", "/nonexistent/x.yaml", "~/x.yaml"])
    elif k == 4:
        val = "x" * r.choice([255, 256, 4096, 5000]) + ".yaml"
    elif k == 5:
        val = "/".join([".."] * r.randint(1, 40)) + "/etc/hostname"
    elif k == 6:
        val = r.choice(['"\\x1b[2J\\x1b[31mred"', '"\\u202egnp.yaml"', '"a\\tb"', '"\\r\\n"'])
    else:
        val = r.choice(["[a, b]", "{a: 1}", "3", "~", "true", "!!binary 'aGk='"])
    if key == "env":
        text = f"env: {val}\nspec: reach(1, 0)\n"
    else:
        text = f"env: rooms9\nspec_file: {val}\n"
    return Case("bad_path", "path.yaml", {"path.yaml": text}, links)


def _atom(r: random.Random) -> str:
    return f"{r.choice(['reach', 'avoid'])}({r.randrange(3)}, {r.randrange(3)})"


def rm_stress(r: random.Random) -> Case:
    """Specs whose reward machines are large or costly to compile."""
    n = r.choice([2, 3, 5, 8, 10, 12, 16, 24, 40, 60, 96, 99])
    k = r.randrange(6)
    if k == 0:  # a choice of many targets
        spec = " or ".join(f"achieve {_atom(r)}" for _ in range(n))
    elif k == 1:  # constrained segments
        spec = "; ".join(f"(achieve {_atom(r)} ensuring {_atom(r)})" for _ in range(min(n, 12)))
    elif k == 2:  # a plain sequence
        spec = "; ".join(_atom(r) for _ in range(n))
    elif k == 3:  # choices of sequences
        spec = " or ".join(
            "(" + "; ".join(_atom(r) for _ in range(r.randint(1, 6))) + ")"
            for _ in range(min(n, 16))
        )
    elif k == 4:  # a wide predicate
        op = r.choice([" | ", " & "])
        spec = "achieve (" + op.join(_atom(r) for _ in range(min(n, 90))) + ")"
    else:  # segments ensuring disjunctions
        spec = "; ".join(
            f"(achieve {_atom(r)} ensuring ({_atom(r)} | {_atom(r)}))" for _ in range(min(n, 10))
        )
    if r.random() < 0.5:
        return Case(
            "rm_stress",
            "rm.spectrl",
            {"rm.spectrl": spec},
            args=["graph", "--rm", "{target}", "--format", "json"],
        )
    method = r.choice(["qrm", "crm", "hrm"])
    extra = f"train: {{method: {method}}}\n"
    if r.random() < 0.3:
        extra = f"train: {{method: {method}, {method}: {{buffer_size: {r.choice([10**5, 10**6, 10**7])}}}}}\n"
    return Case("rm_stress", "rm.yaml", {"rm.yaml": _task("rooms9", spec, extra)})


def deep_spectrl(r: random.Random) -> Case:
    """Bare .spectrl files: deep right-nesting, long chains, many tokens, many bytes."""
    n = r.choice([50, 99, 100, 101, 200, 250, 1000, 5000, 20_000])
    k = r.randrange(7)
    if k == 0:
        text = "achieve a" + " ; (achieve a" * n + ")" * n
    elif k == 1:
        text = "achieve a" + " or (achieve b" * n + ")" * n
    elif k == 2:
        text = "(" * n + "achieve a" + " ensuring b)" * n
    elif k == 3:
        text = "achieve " + "!" * n + "a"
    elif k == 4:
        text = "achieve (" + " | ".join(f"p{i}" for i in range(n * 3)) + ")"
    elif k == 5:
        text = "achieve a\n" + "# comment\n" * (n * 20)
    else:
        text = "achieve (" + "(" * n + "a" + ")" * r.choice([n, n - 1, n + 1]) + ")"
    cmd = r.choice([["check"], ["graph"], ["graph", "--rm"], ["graph", "--format", "json"]])
    return Case("deep_spectrl", "x.spectrl", {"x.spectrl": text}, args=[*cmd, "{target}"])


CURVE_HEADER = (
    "task,method,seed,budget,kind,env_steps,success,ci95_low,ci95_high,episodes,wall_s,env,run_dir"
)
CELL_VALUES = ["nan", "inf", "-inf", "-1", "1e400", "9" * 30, "", "x", "0.5", "1", "0",
               "1e13", "NaN", " 1", "\x00", "\u202e", "../../../../tmp/evil", "a/b", "..",
               "curve", "final", "dirl", "qrm", "1.5", "-0"]  # fmt: skip


def compare_folder(r: random.Random) -> Case:
    """A foreign `dirl compare` folder: a curves.csv with hostile rows, then `--plot`."""
    n_tasks = r.choice([1, 2, 3, 13, 30, 200, 1001])
    rows = []
    for i in range(r.choice([1, 3, 10, n_tasks])):
        row = [f"rooms9/t{i % n_tasks}", r.choice(["dirl", "qrm", "crm"]), str(i % 3), "100",
               r.choice(["curve", "final"]), str(100 * i), "0.5", "", "", "10", "1.0",
               "rooms9", f"r{i}"]  # fmt: skip
        if r.random() < 0.5:
            j = r.randrange(len(row))
            row[j] = r.choice(CELL_VALUES)
        if r.random() < 0.1:
            row = row[: r.randrange(len(row))]
        rows.append(",".join(f'"{c}"' if "," in c else c for c in row))
    header = CURVE_HEADER
    if r.random() < 0.1:
        header = header.replace("budget", "budgets")
    text = header + "\n" + "\n".join(rows) + "\n"
    if r.random() < 0.05:
        text = "\ufeff" + text
    args = ["compare", "--plot", "--out", "{dir}/cmp"]
    if r.random() < 0.4:
        args += ["--xmax", r.choice(["nan", "inf", "-1", "0", "1e6", "1e400", "5"])]
    return Case("compare_folder", "cmp/curves.csv", {"cmp/curves.csv": text}, args=args)


def argv(r: random.Random) -> Case:
    """`dirl compare` / `dirl sweep` argument vectors (jobs are never started: the fuzz
    runner stops a command that gets as far as running them)."""
    task = str(ROOT / "specs" / "rooms9" / "phi1.yaml")
    other = str(ROOT / "specs" / "rooms9" / "phi2.yaml")
    tasks = r.choice([[task], [task, task], [task, other], ["{dir}/nope.yaml"], ["{dir}"], []])
    big = ["9223372036854775807", "9223372036854775808", "1e14", "100000000000000", "-1",
           "nan", "inf", "0", "5", "0-4", "0-100000", "5,5", "", "x", "1.5", "007"]  # fmt: skip
    if r.random() < 0.5:
        args = ["compare", *tasks]
        for opt, vals in (
            ("--seeds", big),
            ("--dirl-budgets", big),
            ("--eval-episodes", big),
            (
                "--budget",
                [
                    "auto:nan",
                    "auto:inf",
                    "auto:3",
                    "1e14",
                    "5e12",
                    "phi1=auto:3",
                    "nope=5",
                    "5,5",
                    "=5",
                    "auto:-1",
                    "1000",
                ],
            ),
            ("--methods", ["qrm,qrm", "dirl", "nope", "", ",", "spectrl,tltl", "dirl,dirl"]),
            ("--jobs", big),
            ("--backend", ["serial", "process", "ray", "nope"]),
        ):
            if r.random() < 0.35:
                args += [opt, r.choice(vals)]
        if r.random() < 0.15:
            args += ["--plot", "--xmax", r.choice(big)]
    else:
        args = ["sweep", *tasks]
        for opt, vals in (
            ("--seeds", big),
            ("--budgets", big),
            ("--eval-episodes", big),
            ("--methods", ["qrm", "nope", "dirl"]),
            ("--workers", big),
            ("--jobs", big),
        ):
            if r.random() < 0.4 or opt == "--seeds":
                args += [opt, *r.choices(vals, k=r.randint(1, 3))]
        args += ["--no-plots"] if r.random() < 0.5 else []
    args += (
        ["--out", "{dir}/out", "--backend", "serial"]
        if "--backend" not in args
        else ["--out", "{dir}/out"]
    )
    return Case("argv", ".", {}, args=args)


CLASSES = [
    token_soup,
    mutation,
    alias_bomb,
    deep_nesting,
    adversarial_number,
    bad_path,
    rm_stress,
    deep_spectrl,
    compare_folder,
    argv,
]


def case(seed: int) -> Case:
    r = random.Random(seed)
    kind = CLASSES[seed % len(CLASSES)]
    if kind is adversarial_number:  # walks the settings: turn k is its k-th case
        return kind(r, seed // len(CLASSES))
    return kind(r)


def write(c: Case, where: Path) -> Path:
    """Write the case's files under ``where`` (which holds a copy of ``envs/``); returns the
    target path."""
    where.mkdir(parents=True, exist_ok=True)
    for rel, text in c.files.items():
        p = where / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(text.encode("utf-8", "surrogatepass"))
    for rel, dest in c.links.items():
        p = where / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.symlink_to(dest)
    return where / c.target
