"""The README's measured tables are exactly what the results files say."""

from lgm_lite.tables import README, render_sections


def test_readme_tables_match_results_files():
    text = README.read_text()
    assert "<!-- world_bench:start -->" in text
    assert render_sections(text) == text, "README tables are stale: run `python -m lgm_lite tables --update-readme`"


def test_readme_quick_start_has_the_two_commands():
    text = README.read_text()
    assert "pip install -r requirements.txt && python -m lgm_lite demo" in text
    assert "\npytest\n" in text
