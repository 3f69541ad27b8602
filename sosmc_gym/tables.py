"""Printed tables that fit the terminal: a grid when it is wide enough, one block per row when it is not.

A table is printed as a grid (a :class:`rich.table.Table`) only when every cell fits on one line at the
output's width (:func:`output_width`: ``COLUMNS`` if set, else the terminal's, :func:`shutil.get_terminal_size`;
output that is not a terminal gets :data:`FULL_WIDTH`, so a pipe or a log keeps the grid). Narrower, each row
becomes a block: its key cells (e.g. rank and policy) on one line, then ``column: value`` pairs packed into
lines of at most the width, broken only between pairs or at the spaces inside a value, so that no number is
ever split across lines. Cells are plain text (no rich markup: ``[um]`` stays ``[um]``), or
:class:`rich.text.Text` to carry a style.
"""

from __future__ import annotations

import os
import shutil
import sys
import textwrap
from collections.abc import Collection, Sequence
from dataclasses import dataclass, field
from typing import IO, Any

#: Width [characters] of a table printed to something that is not a terminal (a pipe, a file, a log).
FULL_WIDTH = 200

#: Indent of a block's ``column: value`` lines.
INDENT = 4

#: Between two ``column: value`` pairs on one line.
SEPARATOR = "   "

Cell = Any  # str or rich.text.Text


def output_width(file: IO[str] | None = None, full: int = FULL_WIDTH) -> int:
    """The width to print tables at: ``COLUMNS`` if it is set, the terminal's width if ``file`` (default
    stdout) is a terminal (both through :func:`shutil.get_terminal_size`), else ``full``."""
    file = sys.stdout if file is None else file
    try:
        tty = file.isatty()
    except (AttributeError, ValueError):  # a closed or file-less stream
        tty = False
    if os.environ.get("COLUMNS", "").strip() or tty:
        return max(1, shutil.get_terminal_size((full, 24)).columns)
    return full


def _text(cell: Cell) -> Any:
    from rich.text import Text

    return cell if isinstance(cell, Text) else Text(str(cell))


def _plain(cell: Cell) -> str:
    return getattr(cell, "plain", None) or ("" if cell is None else str(cell))


@dataclass
class PrintedTable:
    """A table to print: ``header``, ``rows`` (cells: str or :class:`rich.text.Text`), a ``title`` and a
    ``caption`` (notes under it, in ``caption_style``). ``left``: the columns justified left (the others
    right); ``key``: the columns that head a row's block in the narrow layout (default the first two)."""

    header: Sequence[str]
    rows: Sequence[Sequence[Cell]]
    title: str | None = None
    caption: str | None = None
    caption_style: str | None = "red"
    left: Collection[int] = (0,)
    key: Sequence[int] = (0, 1)
    title_style: str | None = None
    kwargs: dict[str, Any] = field(default_factory=dict)

    def rich(self) -> Any:
        """The grid, a :class:`rich.table.Table` (where it is printed narrower than it :meth:`fits`, rich wraps
        and folds its cells)."""
        from rich.table import Table

        table = Table(title=_text(self.title) if self.title else None, title_justify="left",
                      caption=_text(self.caption) if self.caption else None, caption_justify="left",
                      caption_style=self.caption_style, **self.kwargs)  # fmt: skip
        for i, col in enumerate(self.header):
            table.add_column(_text(col), justify="left" if i in self.left else "right", overflow="fold")
        for row in self.rows:
            table.add_row(*(_text(c) for c in row))
        return table

    def fits(self, width: int) -> bool:
        """Whether the grid shows every cell on one line at ``width`` characters."""
        from rich.console import Console

        console = Console(width=100_000, file=_Null())  # the natural width, not clamped to the terminal's
        return console.measure(self.rich()).maximum <= width

    def block_lines(self, width: int) -> list[Any]:
        """The narrow layout: per row its key cells, then its other cells as ``column: value`` pairs
        (:class:`rich.text.Text` lines of at most ``width`` characters unless one word is longer)."""
        from rich.text import Text

        out = []
        key = [k for k in self.key if k < len(self.header)]
        for row in self.rows:
            head = Text()
            for j, k in enumerate(key):
                if j:
                    head.append("  ")
                cell = _text(row[k])
                head.append_text(Text(f"{self.header[k]} {cell.plain.rjust(2)}", style=cell.style)
                                 if k not in self.left else cell)  # e.g. "rank  1", then the policy
            head.stylize("bold")
            out += [Text(line) for line in _wrap(head.plain, width)] if head.cell_len > width else [head]
            pairs = [(self.header[i], _text(c)) for i, c in enumerate(row) if i not in key and _plain(c) != ""]
            line = Text(" " * INDENT)
            for name, value in pairs:
                piece = Text(f"{name}: ", style="dim") + value
                sep = SEPARATOR if line.cell_len > INDENT else ""
                if line.cell_len + len(sep) + piece.cell_len <= width:
                    line.append(sep)
                    line.append_text(piece)
                    continue
                if line.cell_len > INDENT:
                    out.append(line)
                if INDENT + piece.cell_len <= width:
                    line = Text(" " * INDENT) + piece
                    continue
                wrapped = _wrap(piece.plain, width, indent=" " * INDENT)
                out += [Text(w) for w in wrapped[:-1]]
                line = Text(wrapped[-1])
            if line.cell_len > INDENT:
                out.append(line)
        return out

    def print(self, console: Any) -> None:
        """Print to the :class:`rich.console.Console` ``console``: the grid if it fits its width, else the
        blocks (the title and the caption wrapped at spaces)."""
        width = console.width
        if self.fits(width):
            console.print(self.rich())
            return
        from rich.text import Text

        if self.title:
            for line in _wrap(self.title, width):
                console.print(Text(line, style=self.title_style or "italic"), overflow="ignore", crop=False)
        for line in self.block_lines(width):
            console.print(line, overflow="ignore", crop=False, no_wrap=True)
        if self.caption:
            for para in self.caption.splitlines():
                for line in _wrap(para, width):
                    console.print(Text(line, style=self.caption_style or ""), overflow="ignore", crop=False)


def _wrap(text: str, width: int, indent: str = "") -> list[str]:
    """``text`` wrapped at spaces into lines of at most ``width`` (a longer word keeps its line whole)."""
    return textwrap.wrap(text, width=max(width, len(indent) + 1), initial_indent=indent, subsequent_indent=indent,
                         break_long_words=False, break_on_hyphens=False) or [indent]


class _Null:
    """A write-only sink (measuring needs a console, not an output)."""

    def write(self, _: str) -> int:
        return 0

    def flush(self) -> None:
        pass

    def isatty(self) -> bool:
        return False


def print_table(table: PrintedTable, console: Any = None) -> None:
    """Print ``table`` to ``console`` (default: stdout at :func:`output_width`)."""
    if console is None:
        from rich.console import Console

        console = Console(width=output_width())
    table.print(console)


__all__ = ["FULL_WIDTH", "PrintedTable", "output_width", "print_table"]
