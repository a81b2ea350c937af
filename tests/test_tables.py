"""The fixed-width text tables of the summary files."""

from fml_drake.systems.runs.tables import Column, text_table

COLUMNS = (Column("exp", 3), Column("scenario", 10, left=True, gap=2), Column("kappa", 7, spec=".3f"),
           Column("err", 6, "mm", ".1f"))


def test_titles_units_and_values_share_their_columns():
    lines = text_table(COLUMNS, [(1, "empty", 0.86312, 0.04)])
    assert lines == ["exp  scenario     kappa    err",
                     "                            mm",
                     "  1  empty        0.863    0.0"]


def test_a_short_row_runs_on_as_text_from_its_last_column():
    (_, _, line) = text_table(COLUMNS, [(3, "late_box", "not executed: no plan")])
    assert line == "  3  late_box   not executed: no plan"
