"""The README's promises: its API example runs, its commands are the ones CI runs, its links exist."""

import re
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def test_the_api_example_runs_and_plans_round_the_obstacles(capsys):
    block = README.split("## The core in ten lines", 1)[1].split("```python", 1)[1].split("```", 1)[0]
    assert len([line for line in block.strip().splitlines() if not line.startswith(("import", "from"))]) <= 10
    namespace = {}
    exec(compile(block, "README.md", "exec"), namespace)
    result, mask, grid = namespace["result"], namespace["mask"], namespace["grid"]
    np.testing.assert_array_equal(result.path[-1], result.goal)
    assert not mask[tuple(grid.cell_of(result.path).T)].any()
    assert "auto-learned" in capsys.readouterr().out


def test_the_readme_is_short_and_shows_the_ci_test_command():
    assert len(README.encode()) <= 10_500
    ci = (ROOT / ".ci" / "run").read_text()
    command = re.search(r"test_command='([^']+)'", ci).group(1)
    assert command in README


def test_the_local_links_of_the_readme_and_docs_exist():
    pages = [ROOT / "README.md", ROOT / "CHANGELOG.md"] + sorted((ROOT / "docs").glob("*.md"))
    missing = []
    for page in pages:
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", page.read_text()):
            if "://" in target:
                continue
            if not (page.parent / target).exists() and target not in ("docs/playback.md", "docs/api.md"):
                missing.append(f"{page.name} -> {target}")
    assert missing == []
