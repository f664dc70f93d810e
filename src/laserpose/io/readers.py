"""One registry of CL readers, chosen by ``--format`` or by the file's extension."""

from __future__ import annotations

import os
from typing import Callable

from laserpose.core.model import CLData
from laserpose.errors import InputError
from laserpose.io.apt import parse_apt
from laserpose.io.clcsv import parse_cl_csv
from laserpose.io.files import read_text_file

# format name -> (parser of text, extensions)
READERS: dict[str, tuple[Callable[[str, str], CLData], tuple[str, ...]]] = {
    "csv": (parse_cl_csv, (".csv", ".txt")),
    "apt": (parse_apt, (".apt", ".cl", ".cls")),
}


def register(name: str, parser: Callable[[str, str], CLData], extensions: tuple[str, ...]) -> None:
    READERS[name] = (parser, extensions)


def format_of(path: str, fmt: str | None) -> str:
    if fmt:
        if fmt not in READERS:
            raise InputError(f"unknown format {fmt!r} (one of: {', '.join(READERS)})", path=path)
        return fmt
    ext = os.path.splitext(path)[1].lower()
    for name, (_, exts) in READERS.items():
        if ext in exts:
            return name
    return "csv"


def read_cl(path: str, fmt: str | None = None, machine=None) -> CLData:
    """Read CL data of any registered format.

    With ``machine`` given, a CL feed (APT ``FEDRAT``) that differs from the
    machine's feed adds a warning: the machine's feed defines the model.
    """
    name = format_of(path, fmt)
    text = read_text_file(path, what="CL file")
    cl = READERS[name][0](text, path)
    feeds = cl.info.get("cl_feed_mm_min", [])
    if machine is not None and any(f != machine.feed_mm_min for f in feeds):
        cl.warnings.append(f"{path}: CL feed(s) {', '.join(f'{f:g}' for f in feeds)} mm/min differ from the "
                           f"machine's {machine.feed_mm_min:g} mm/min; the machine's feed is used")
    return cl
