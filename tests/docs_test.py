"""Every Python example in the README and in the documentation's pages runs; the README's links lead somewhere."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
PAGES = [README, *sorted((ROOT / "docs").rglob("*.md"))]
BLOCKS = [(page, code) for page in PAGES if "_build" not in page.parts
          for code in re.findall(r"```python\n(.*?)```", page.read_text(encoding="utf-8"), flags=re.S)]  # fmt: skip


@pytest.mark.parametrize(("page", "code"), BLOCKS,
                         ids=[f"{p.relative_to(ROOT)}-{i}" for i, (p, _) in enumerate(BLOCKS)])  # fmt: skip
def test_example_runs(page: Path, code: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    exec(compile(code, str(page), "exec"), {"__name__": "docs"})  # noqa: S102


def test_the_readme_has_examples_and_its_links_lead_somewhere() -> None:
    text = README.read_text(encoding="utf-8")
    assert re.search(r"```python\n", text)
    targets = re.findall(r"\]\(((?!https?:)[^)#]+)\)", text)
    assert targets
    missing = [t for t in targets if not (ROOT / t).exists()]
    assert not missing, missing
