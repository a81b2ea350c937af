"""Fixed-width text tables of the commands' ``summary.txt`` files and their printed output."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Column", "text_table"]


@dataclass(frozen=True)
class Column:
    """One column: its title, its unit (the second header line), its width and how a value is
    written (a format spec such as ``".3f"``, applied to numbers; text is written as given).
    ``left`` aligns it left; ``gap`` spaces separate it from the column before."""

    title: str
    width: int
    unit: str = ""
    spec: str = ""
    left: bool = False
    gap: int = 1

    def cell(self, value) -> str:
        text = value if isinstance(value, str) else format(value, self.spec)
        return f"{text:<{self.width}}" if self.left else f"{text:>{self.width}}"


def text_table(columns, rows) -> list[str]:
    """The title line, the unit line and a line per row.

    A row is a sequence of values, one per column. A shorter row (a row with nothing to
    measure) has its last value written as free text where its column starts, for example
    ``(3, "box_added_later", "not executed: ...")``.
    """
    def line(values):
        free = len(values) < len(columns)
        return "".join((" " * c.gap if i else "") + (str(v) if free and i == len(values) - 1 else c.cell(v))
                       for i, (c, v) in enumerate(zip(columns, values)))

    return [line([c.title for c in columns]), line([c.unit for c in columns])] + [line(row) for row in rows]
