"""Reader of the parameter assignments in Itasca FISH data files (no PFC, no command evaluation).

FISHTank parameter files (``mpParams.p2dat``, ``mvParams.p2dat``, ``ctParams.p2dat``,
``ttParams.p2dat``) set global FISH variables inside function definitions that the same file then
calls::

    def mpSetFJParams           ; or: define ... / fish define ... (PFC 6, 7)
      fjm_emod = 3.0e9          ; comment
      cm_Dlo(1) = 1.6e-3        ; array element
    end
    @mpSetFJParams              ; the call that makes the assignments happen

This module reads such files the way FISH would run them, as far as parameter files need:

* ``;`` starts a comment (outside quotes); a line ending in ``...`` or ``&`` continues on the next.
* Names are case-insensitive. ``def NAME``, ``define NAME`` and ``fish define NAME`` start a
  function, ``end`` closes it; its assignments take effect only when the function is called
  (``@NAME``, ``[NAME]``, or a bare ``NAME`` line inside another executed function). The
  assignments of a function the files never call are reported, not applied.
* Values are evaluated by :mod:`fjcal.fishtank.expr`: numbers, strings, ``true``/``false`` and
  arithmetic on them and on variables assigned before; ``NAME = array.create(...)`` declares an
  array.
* Inline FISH on its own line, ``[fjm_emod = 10.2e9]`` (several groups per line allowed), and a
  plain ``NAME = value`` line outside any function are read as assignments too.
* ``return`` ends the file. Every other statement (PFC commands, ``command ... endcommand``
  blocks, calls of functions not defined in the files, ``local`` variables) is recorded as
  :class:`Skipped` with the reason. Control flow (``if``, ``loop``, ``case_of``, ...) in an
  executed function raises :class:`FishError`: parameter files should not need it and reading
  round it could apply the wrong branch.

:func:`read_fish` returns a :class:`FishValues`: the final value of every variable with the place
it was set, and everything that was not run.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from fjcal.fishtank.expr import ARRAY, NAME, NotEvaluable, Value, evaluate, index_key

__all__ = ["ARRAY", "Assignment", "FishError", "FishValues", "Skipped", "Source", "read_fish"]

_NAME = NAME
_DEF_RE = re.compile(rf"^(?:fish\s+define|define|def)\s+({_NAME})\s*(?:\(.*\))?\s*$", re.IGNORECASE)
_CALL_RE = re.compile(rf"^@?({_NAME})\s*(?:\((.*)\))?\s*$", re.DOTALL)
_ASSIGN_RE = re.compile(
    rf"^(?:(global|local)\s+)?({_NAME})\s*(?:\((.*?)\))?\s*=(?!=)\s*(.+)$",
    re.IGNORECASE | re.DOTALL,
)
_CONTROL = (
    "if",
    "else",
    "endif",
    "end_if",
    "loop",
    "endloop",
    "end_loop",
    "case_of",
    "caseof",
    "case",
    "end_case",
    "endcase",
    "section",
    "end_section",
    "endsection",
    "exit",
    "continue",
    "while",
)
_COMMAND_START = ("command",)
_COMMAND_END = ("endcommand", "end_command")


class FishError(ValueError):
    """A statement the reader cannot take; names the file, the line and the variable."""

    def __init__(self, source: Source, message: str, *, name: str | None = None) -> None:
        prefix = f"{source.where}: " + (f"{name}: " if name else "")
        super().__init__(prefix + message)
        self.source = source
        self.name = name


@dataclass(frozen=True)
class Source:
    """Where a statement is: file, first line number (1-based) and its text."""

    file: Path
    line: int
    text: str

    @property
    def where(self) -> str:
        """``file:line`` as shown in messages."""
        return f"{self.file}:{self.line}" if self.line else str(self.file)


@dataclass(frozen=True)
class Assignment:
    """One variable set by the files.

    ``name`` is as written (``cm_Dlo(1)``), ``key`` the case-folded form used for look-up
    (``cm_dlo(1)``); ``value`` is ``None`` when the right-hand side could not be evaluated
    (``reason`` says why).
    """

    name: str
    key: str
    value: Value | None
    source: Source
    reason: str = ""


@dataclass(frozen=True)
class Skipped:
    """A statement the reader did not run, with the reason."""

    source: Source
    reason: str


@dataclass(frozen=True)
class FishValues:
    """The outcome of reading FISH files.

    Attributes
    ----------
    values
        Final assignment of every global variable, by key (case-folded; array elements as
        ``name(i)``), in the order first set.
    skipped
        Statements not run, in file order.
    files
        The files read.
    """

    values: Mapping[str, Assignment]
    skipped: tuple[Skipped, ...]
    files: tuple[Path, ...]


# ------------------------------------------------------------------------------------------------
# Lines


def _strip_comment(line: str) -> str:
    quote = ""
    for i, ch in enumerate(line):
        if quote:
            if ch == quote:
                quote = ""
        elif ch in "'\"":
            quote = ch
        elif ch == ";":
            return line[:i]
    return line


def _logical_lines(file: Path, text: str) -> list[Source]:
    """Comment-free statements with their first line number; continuations joined."""
    out: list[Source] = []
    pending = ""
    start = 0
    for number, raw in enumerate(text.splitlines(), start=1):
        line = _strip_comment(raw).rstrip()
        if not pending:
            start = number
        cont = False
        for mark in ("...", "&"):
            if line.endswith(mark):
                line, cont = line[: -len(mark)], True
                break
        pending = f"{pending} {line.strip()}" if pending else line.strip()
        if cont:
            continue
        if pending:
            out.append(Source(file, start, pending))
        pending = ""
    if pending:
        out.append(Source(file, start, pending))
    return out


def _inline_groups(text: str) -> list[str] | None:
    """The statements of a line made only of ``[...]`` groups, else None."""
    groups: list[str] = []
    rest = text.strip()
    if not rest.startswith("["):
        return None
    while rest:
        if not rest.startswith("["):
            return None
        depth, quote = 0, ""
        for i, ch in enumerate(rest):
            if quote:
                quote = "" if ch == quote else quote
            elif ch in "'\"":
                quote = ch
            elif ch == "[":
                depth += 1
            elif ch == "]":
                depth -= 1
                if depth == 0:
                    groups.append(rest[1:i].strip())
                    rest = rest[i + 1 :].strip()
                    break
        else:
            return None
    return groups


# ------------------------------------------------------------------------------------------------
# Files, functions and execution


@dataclass
class _Function:
    name: str
    source: Source
    body: list[Source] = field(default_factory=list)
    called: bool = False


@dataclass
class _State:
    values: dict[str, Assignment] = field(default_factory=dict)
    skipped: list[Skipped] = field(default_factory=list)
    functions: dict[str, _Function] = field(default_factory=dict)

    def lookup(self, local: Mapping[str, Value]) -> dict[str, Value]:
        table: dict[str, Value] = {
            k: a.value for k, a in self.values.items() if a.value is not None
        }
        table.update(local)
        return table


def _first_word(text: str) -> str:
    m = re.match(r"[A-Za-z_][A-Za-z0-9_.]*", text)
    return m.group(0).lower() if m else ""


def _assign(state: _State, source: Source, text: str, local: dict[str, Value]) -> bool:
    """Run ``text`` if it is an assignment; False if it is not one."""
    m = _ASSIGN_RE.match(text)
    if not m:
        return False
    scope, name, index, rhs = m.group(1), m.group(2), m.group(3), m.group(4)
    low = name.lower()
    table = state.lookup(local)
    key = low
    shown = name
    if index is not None:
        try:
            args = [evaluate(part, table) for part in _split_args(index)]
            key = index_key(low, args)
        except NotEvaluable as exc:
            raise FishError(
                source, f"array index ({index}) cannot be read: {exc}", name=name
            ) from None
        shown = f"{name}({index.strip()})"
    try:
        value: Value | None = evaluate(rhs, table)
        reason = ""
    except NotEvaluable as exc:
        value, reason = None, f"right-hand side {rhs.strip()!r} not evaluated: {exc}"
    if scope and scope.lower() == "local":
        if value is not None:
            local[key] = value
        state.skipped.append(Skipped(source, f"local variable {name} (not a parameter)"))
        return True
    state.values.pop(key, None)  # keep the order of the last assignment
    state.values[key] = Assignment(shown, key, value, source, reason)
    return True


def _split_args(text: str) -> list[str]:
    parts, depth, cur = [], 0, ""
    for ch in text:
        if ch == "(":
            depth += 1
        elif ch == ")":
            depth -= 1
        if ch == "," and depth == 0:
            parts.append(cur)
            cur = ""
        else:
            cur += ch
    parts.append(cur)
    return parts


def _call(state: _State, source: Source, text: str, depth: int) -> bool:
    """Run ``text`` if it calls a function defined in the files; record other calls."""
    m = _CALL_RE.match(text)
    if not m:
        return False
    name = m.group(1).lower()
    fn = state.functions.get(name)
    if fn is None:
        if text.startswith("@") or m.group(2) is not None:
            state.skipped.append(
                Skipped(
                    source,
                    f"call of {m.group(1)}, a FISH function not defined in these files (not run)",
                )
            )
            return True
        return False
    if depth > 50:
        raise FishError(source, f"calls of {fn.name} nest more than 50 deep (recursion?)")
    fn.called = True
    _run_body(state, fn, depth + 1)
    return True


def _run_body(state: _State, fn: _Function, depth: int) -> None:
    local: dict[str, Value] = {}
    in_command: Source | None = None
    for source in fn.body:
        text = source.text
        word = _first_word(text)
        if in_command is not None:
            if word in _COMMAND_END:
                state.skipped.append(
                    Skipped(
                        in_command,
                        f"command ... endcommand block in {fn.name} (PFC commands, not run)",
                    )
                )
                in_command = None
            continue
        if word in _COMMAND_START and text.strip().lower() == word:
            in_command = source
            continue
        if word in _CONTROL:
            raise FishError(
                source,
                f"'{word}' in function {fn.name}: control flow is not read "
                "by the importer; write the parameter assignments plainly",
            )
        if word == "return":
            return
        if _assign(state, source, text, local):
            continue
        if _call(state, source, text, depth):
            continue
        state.skipped.append(Skipped(source, f"statement in function {fn.name} not read"))
    if in_command is not None:
        raise FishError(in_command, f"command block in function {fn.name} has no endcommand")


def _read_text(file: Path) -> str:
    try:
        data = file.read_bytes()
    except FileNotFoundError:
        raise FishError(Source(file, 0, ""), "file not found") from None
    except OSError as exc:
        raise FishError(Source(file, 0, ""), f"cannot read: {exc}") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        return data.decode("latin-1")


def _run_file(state: _State, file: Path) -> None:
    lines = _logical_lines(file, _read_text(file))
    open_fn: _Function | None = None
    for k, source in enumerate(lines):
        text = source.text
        if open_fn is not None:
            if text.strip().lower() == "end":
                state.functions[open_fn.name.lower()] = open_fn
                open_fn = None
            else:
                open_fn.body.append(source)
            continue
        m = _DEF_RE.match(text)
        if m:
            open_fn = _Function(m.group(1), source)
            continue
        word = _first_word(text)
        if word == "return" and text.strip().lower() == "return":
            for rest in lines[k + 1 :]:
                state.skipped.append(Skipped(rest, "after return (not run)"))
            return
        groups = _inline_groups(text)
        statements = groups if groups is not None else [text]
        for stmt in statements:
            if not stmt:
                continue
            here = source if groups is None else Source(source.file, source.line, stmt)
            if word in _CONTROL and groups is None:
                raise FishError(here, f"'{word}' outside a function: control flow is not read")
            if _assign(state, here, stmt, {}):
                continue
            if (groups is not None or stmt.startswith("@")) and _call(state, here, stmt, 0):
                continue
            state.skipped.append(
                Skipped(here, "PFC command (not run)" if groups is None else "inline FISH not read")
            )
    if open_fn is not None:
        raise FishError(open_fn.source, f"function {open_fn.name} has no 'end'")


def read_fish(files: Iterable[str | Path]) -> FishValues:
    """Read FISH data files in order, as one run of PFC would.

    Parameters
    ----------
    files
        Paths, read in the order given (functions of earlier files can be called from later
        ones; a later assignment replaces an earlier one).

    Raises
    ------
    FishError
        A file cannot be read, a function is not closed, or an executed function uses control
        flow; the message names the file and line.
    """
    state = _State()
    paths = tuple(Path(f) for f in files)
    for path in paths:
        _run_file(state, path)
    for fn in state.functions.values():
        if not fn.called:
            for source in fn.body:
                if _ASSIGN_RE.match(source.text):
                    state.skipped.append(
                        Skipped(
                            source, f"in function {fn.name}, which the files never call (not run)"
                        )
                    )
    return FishValues(values=dict(state.values), skipped=tuple(state.skipped), files=paths)
