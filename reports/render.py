"""A formatted table (grouped columns, best bold and second underlined) as Markdown or LaTeX (booktabs)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

BEST, SECOND = "best", "second"


@dataclass(frozen=True)
class Formatted:
    """A table ready to print: header groups over sub-columns, one label and cells per row, marks per cell."""

    title: str
    groups: tuple[tuple[str, tuple[str, ...]], ...]
    """(group heading, its sub-column headings), left to right."""
    rows: tuple[tuple[str, tuple[str, ...]], ...]
    """(row label, cell text per sub-column)."""
    marks: tuple[tuple[str, ...], ...]
    """BEST, SECOND or "" per cell."""
    notes: tuple[str, ...] = field(default=())
    label_heading: str = "Method"


def rank_marks(values: Sequence[float | None], higher_is_better: bool) -> list[str]:
    """BEST for the best value (ties too), SECOND for the next distinct one; "" for the rest and for gaps.

    `values` should be rounded as printed, so cells that look equal are marked alike.
    """
    present = sorted({v for v in values if v is not None and not math.isnan(v)}, reverse=higher_is_better)
    if len(present) < 2:
        return ["" for _ in values]
    mark = {present[0]: BEST, present[1]: SECOND}
    return [mark.get(v, "") if v is not None and not math.isnan(v) else "" for v in values]


def to_markdown(table: Formatted) -> str:
    """GitHub Markdown: one header row "group: column", bold **best**, underlined <u>second</u>."""
    headings = [table.label_heading] + [f"{group}: {column}" for group, columns in table.groups for column in columns]
    lines = ["| " + " | ".join(headings) + " |", "| " + " | ".join(["---"] + ["---:"] * (len(headings) - 1)) + " |"]
    for (label, cells), marks in zip(table.rows, table.marks):
        shown = [_markdown_cell(cell, mark) for cell, mark in zip(cells, marks)]
        lines.append("| " + " | ".join([label.replace("|", "/"), *shown]) + " |")
    return "\n".join(lines) + "\n" + "".join(f"\n{note}\n" for note in table.notes)


def to_latex(table: Formatted, label: str) -> str:
    """A booktabs `table` environment: \\toprule, a grouped header with \\cmidrule, \\midrule, \\bottomrule."""
    widths = [len(columns) for _, columns in table.groups]
    spec = "l" + "".join("c" * width for width in widths)
    group_cells, rules, start = [], [], 2
    for (group, _), width in zip(table.groups, widths):
        group_cells.append(f"\\multicolumn{{{width}}}{{c}}{{\\textbf{{{latex_escape(group)}}}}}")
        rules.append(f"\\cmidrule(lr){{{start}-{start + width - 1}}}")
        start += width
    columns = [latex_escape(column) for _, group_columns in table.groups for column in group_columns]
    lines = ["\\begin{table}[t]", "\\centering", f"\\caption{{{latex_escape(table.title)}}}", f"\\label{{{label}}}",
             f"\\begin{{tabular}}{{{spec}}}", "\\toprule",
             f"\\textbf{{{latex_escape(table.label_heading)}}} & " + " & ".join(group_cells) + " \\\\",
             " ".join(rules), " & " + " & ".join(columns) + " \\\\", "\\midrule"]
    for (row_label, cells), marks in zip(table.rows, table.marks):
        shown = [_latex_cell(cell, mark) for cell, mark in zip(cells, marks)]
        lines.append(latex_escape(row_label) + " & " + " & ".join(shown) + " \\\\")
    lines += ["\\bottomrule", "\\end{tabular}"]
    if table.notes:
        lines += ["\\par\\smallskip", "\\footnotesize " + " ".join(latex_escape(note) for note in table.notes)]
    lines.append("\\end{table}")
    return "\n".join(lines) + "\n"


def latex_escape(text: str) -> str:
    """Text with LaTeX's special characters escaped (and the warning dagger and em dash as LaTeX)."""
    replacements = {"\\": "\\textbackslash{}", "&": "\\&", "%": "\\%", "$": "\\$", "#": "\\#", "_": "\\_",
                    "{": "\\{", "}": "\\}", "~": "\\textasciitilde{}", "^": "\\textasciicircum{}",
                    "†": "$^\\dagger$", "—": "---", "±": "$\\pm$", "×": "$\\times$", "≥": "$\\geq$", "<": "$<$",
                    ">": "$>$"}
    return "".join(replacements.get(ch, ch) for ch in text)


def _markdown_cell(cell: str, mark: str) -> str:
    if mark == BEST:
        return f"**{cell}**"
    if mark == SECOND:
        return f"<u>{cell}</u>"
    return cell


def _latex_cell(cell: str, mark: str) -> str:
    text = latex_escape(cell)
    if mark == BEST:
        return f"\\textbf{{{text}}}"
    if mark == SECOND:
        return f"\\underline{{{text}}}"
    return text
