"""``dirl store ls / du / gc``: what the edge store holds, its size, and cleaning it."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from dirl_cli.cli.common import StoreDir, console
from dirl_cli.cli.helptext import DirlTyper
from dirl_cli.core.errors import DirlError, sanitize

store_app = DirlTyper(
    help="The edge store: DiRL edges kept across runs (docs/edge-store.md).",
    no_args_is_help=True,
)


def _open(store: Path | None, must_exist: bool = True):
    from dirl_cli.store import ENV_VAR, EdgeStore, default_dir

    root = store if store is not None else default_dir()
    if root is None:
        raise DirlError(f"no edge store: {ENV_VAR} is off; pass --store DIR")
    s = EdgeStore(root)
    if store is not None and must_exist and not s.root.exists():
        raise DirlError(
            f"{s.root}: no such edge store (give the folder `dirl train --store` wrote)"
        )
    s.check_root()
    return s


def _size(n: int) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} GiB"


def _age(s: float) -> str:
    for unit, n in (("d", 86400), ("h", 3600), ("m", 60)):
        if s >= n:
            return f"{s / n:.0f}{unit}"
    return f"{s:.0f}s"


def _say(text: str) -> None:
    """One line to the terminal; text read from a record cannot drive it."""
    text = sanitize(text).replace("\n", " ").replace("\r", " ")
    console.print(text, markup=False, highlight=False, soft_wrap=True)


@store_app.command("ls")
def ls_cmd(store: StoreDir = None) -> None:
    """One line per record: key, world, target, safety, where it starts, learner, seed,
    estimate, steps, size, age."""
    from dirl_cli.store import list_records

    s = _open(store)
    items = list_records(s)
    if not items:
        _say(f"{s.root}: no records")
        return
    targets = {
        it.path.name: (it.data or {}).get("inputs", {}).get("target", "?")
        for it in items
        if not it.problem
    }

    def start(keys: list) -> str:
        """Where the edge starts: the targets of the edges whose reached states it starts
        from, in order (a key not in this store by its first 12 characters)."""
        if not keys:
            return "from the initial states"
        return "after " + " -> ".join(targets.get(str(k), str(k)[:12]) for k in keys)

    for it in items:
        if it.problem:
            _say(f"{it.path.name[:12]}  damaged: {it.problem}  {_size(it.size)}")
            continue
        try:
            _say(_ls_line(it, start))
        except (TypeError, AttributeError, KeyError, ValueError):  # fields of the wrong type
            _say(f"{it.path.name[:12]}  damaged: a field of the wrong type  {_size(it.size)}")


def _ls_line(it, start) -> str:
    """One record's `dirl store ls` line (TypeError and the like for a malformed field)."""
    d = it.data or {}
    inp, about = d.get("inputs", {}), d.get("about", {})
    attempt = f" (retry {inp['attempt']})" if "attempt" in inp else ""
    return (
        f"{it.path.name[:12]}  {about.get('world', '?')}  {inp.get('target', '?')}  "
        f"ensuring {inp.get('safety', '?')}  {start(inp.get('start') or [])}  "
        f"{inp.get('learner', {}).get('name', '?')}  "
        f"seed {inp.get('seed', '?')}{attempt}  p = {d['successes'] / max(1, d['episodes']):.3f} "
        f"({d['successes']}/{d['episodes']})  "
        f"{d['train_env_steps'] + d['estimate_env_steps']:,} env steps  "
        f"{_size(it.size)}  {_age(it.age_s)}"
    )


@store_app.command("du")
def du_cmd(store: StoreDir = None) -> None:
    """Total size and number of records (leftover temporary files and locks included)."""
    from dirl_cli.store import dir_size, list_records

    s = _open(store)
    items = list_records(s, check=False)
    left = list(s.leftovers())
    size = sum(i.size for i in items)
    extra = sum(dir_size(p) for p in left)
    steps = 0
    for i in list_records(s):
        if i.data:
            steps += i.data["train_env_steps"] + i.data["estimate_env_steps"]
    _say(
        f"{s.root}: {len(items)} record{'' if len(items) == 1 else 's'}, {_size(size + extra)} "
        f"({len(left)} lock or temporary file{'' if len(left) == 1 else 's'}); "
        f"their edges cost {steps:,} env steps to train"
    )


@store_app.command("gc")
def gc_cmd(
    store: StoreDir = None,
    older_than: Annotated[
        str | None,
        typer.Option(
            "--older-than",
            help="Also remove records not used for this long: 30d, 12h, 90m, 2w.",
            show_default=False,
        ),
    ] = None,
    dry_run: Annotated[bool, typer.Option("--dry-run", help="Only say what would go.")] = False,
) -> None:
    """Remove damaged records, dead writers' temporary folders, stale locks (--older-than: unused records)."""
    from dirl_cli.store import collect, parse_age

    age = None
    if older_than is not None:
        try:
            age = parse_age(older_than)
        except ValueError:
            raise DirlError(
                f"--older-than {older_than!r}: not a duration; give a number and a unit, "
                "e.g. 30d, 12h, 90m, 2w"
            ) from None
    s = _open(store)
    out = collect(s, age, dry_run=dry_run)
    verb = "would remove" if dry_run else "removed"
    for p in out.records:
        _say(f"{verb} {p.name[:12]} (unused for longer than {older_than})")
    for p in out.damaged:
        _say(f"{verb} {p.name[:12]} (damaged)")
    _say(
        f"{s.root}: {verb} {len(out.records)} unused and {len(out.damaged)} damaged "
        f"record{'' if len(out.records) + len(out.damaged) == 1 else 's'}, "
        f"{len(out.temporary)} temporary folder{'' if len(out.temporary) == 1 else 's'}, "
        f"{len(out.locks)} stale lock{'' if len(out.locks) == 1 else 's'} ({_size(out.bytes)})"
        + (f"; could not remove {len(out.kept)}: {out.kept[0][1]}" if out.kept else "")
    )
    for p, why in out.kept[:20]:
        _say(f"kept {p} ({why})")


def register(app: typer.Typer) -> None:
    app.add_typer(store_app, name="store")
