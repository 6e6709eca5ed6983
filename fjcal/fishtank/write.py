"""Writing an imported case: the commented case file, checked to read back to the same case."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import yaml

from fjcal import __version__
from fjcal.config import CaseError, load_case
from fjcal.fishtank.convert import FishtankError, Imported, convert, where
from fjcal.fishtank.fish import FishError, read_fish

__all__ = ["import_fishtank", "render_case"]


def _scalar(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        text = repr(value)
        mantissa, _, exp = text.partition("e")
        if exp:
            if "." not in mantissa:
                mantissa += ".0"
            if exp[0] not in "+-":
                exp = "+" + exp
            text = f"{mantissa}e{exp}"
        return text
    if isinstance(value, int):
        return str(value)
    return yaml.safe_dump(value, default_style=None).splitlines()[0]


def _comment_block(title: str, lines: list[str]) -> list[str]:
    if not lines:
        return [f"# {title}: none"]
    return [f"# {title}:"] + [f"#   {line}" for line in lines]


def render_case(imported: Imported) -> str:
    """The case file text: a header listing what was converted and what was not, then every
    key with a comment naming its FISHTank source."""
    head = [
        (
            f"# fjcal case imported from FISHTank parameter files (fjcal {__version__}, "
            "`fjcal import-fishtank`; the map: doc/pfc.md)."
        ),
        "# Files read, in order: " + ", ".join(str(f) for f in imported.files),
        "# Units SI (Pa, m, s, kg), angles in degrees, as in FISHTank. Schema: fjcal/config.py.",
        "#",
    ]
    head += _comment_block(
        "Converted with a change of convention", [n.line() for n in imported.converted]
    )
    head += _comment_block(
        "NOT UNDERSTOOD (not in this case)", [n.line() for n in imported.unknown]
    )
    head += _comment_block(
        "Understood, not reproduced by fjcal", [n.line() for n in imported.not_reproduced]
    )
    head += _comment_block(
        "Statements not run",
        [f"{s.source.text[:80]} ({where(s.source)}): {s.reason}" for s in imported.skipped],
    )
    body = []
    data = imported.case.to_dict()
    for top in ("name", "seed"):
        body.append(_line(top, data[top], imported.comments.get(top, ""), 0))
    for section in ("packing", "micro", "targets", "loading", "calibration", "parallel"):
        body.append(f"{section}:")
        for key, value in data[section].items():
            body.append(_line(key, value, imported.comments.get(f"{section}.{key}", ""), 2))
    return "\n".join([*head, "", *body]) + "\n"


def _line(key: str, value: Any, comment: str, indent: int) -> str:
    text = f"{' ' * indent}{key}: {_scalar(value)}"
    if comment:
        text = f"{text:<34} # {comment}"
    return text


def import_fishtank(
    files: Iterable[str | os.PathLike[str]],
    out: str | os.PathLike[str],
    *,
    force: bool = False,
    name: str | None = None,
) -> Imported:
    """Read FISHTank parameter files and write the fjcal case file ``out``.

    Parameters
    ----------
    files
        FISHTank parameter files (e.g. ``mpParams.p2dat``, ``mvParams.p2dat``,
        ``CompTest/ctParams.p2dat``, ``TenTest/ttParams.p2dat``), read in this order.
    out
        Case file to write; an existing file is kept unless ``force``.
    name
        Case name (default: ``cm_matName``).

    Raises
    ------
    FishtankError
        Bad input (file, line and variable named), or ``out`` exists without ``force``.
    """
    target = Path(out)
    if target.exists() and not force:
        raise FishtankError(f"{target}: exists; use --force to overwrite it", key="out")
    try:
        fish = read_fish(files)
    except FishError as exc:
        raise FishtankError(str(exc), key=exc.name) from exc
    imported = convert(fish, name=name)
    for finding in imported.case.findings():  # a unit mistake in the FISHTank files
        if finding.error:
            raise FishtankError(
                f"the imported case is implausible: {finding.text}", key=finding.check
            )
    text = render_case(imported)
    target.parent.mkdir(parents=True, exist_ok=True)
    # a temporary file of its own (not OUT.tmp): two imports into the same --out --force never
    # read back each other's text; the last replace wins with a whole, checked file
    fd, name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    tmp = Path(name)
    with os.fdopen(fd, "w", encoding="utf-8") as stream:
        stream.write(text)
    tmp.chmod(0o644)  # mkstemp makes it private; a case file is for reading
    try:
        back = load_case(tmp)
    except CaseError as exc:  # the writer is wrong, not the input
        tmp.unlink()
        raise RuntimeError(f"the written case does not read back: {exc}") from exc
    if back != imported.case:
        tmp.unlink()
        raise RuntimeError("the written case reads back different from the converted one")
    tmp.replace(target)
    return imported
