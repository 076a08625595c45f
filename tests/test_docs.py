"""The front door and the pages it links to: the README stays short, and every file the docs name exists."""

import os
import re

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PAGES = ["README.md", "CHANGELOG.md", "sweeps/README.md"] + sorted(
    os.path.join("docs", name) for name in os.listdir(os.path.join(ROOT, "docs")) if name.endswith(".md"))


def _text(page):
    with open(os.path.join(ROOT, page), encoding="utf-8") as handle:
        return handle.read()


def test_readme_is_a_front_door():
    lines = _text("README.md").splitlines()
    assert len(lines) <= 150, f"README.md has {len(lines)} lines; the reference belongs in docs/guide.md"
    assert lines[0] == "# tecvp-jax" and lines[2] == "```bash"
    assert "tecvp sweep" in lines[3] and lines[4].startswith("python -m pytest")
    assert "docs/videos/tripod.gif" in "\n".join(lines[:20])


def test_every_linked_or_named_doc_exists():
    missing = []
    for page in PAGES:
        text = _text(page)
        base = os.path.dirname(os.path.join(ROOT, page))
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text):
            if "://" not in target and not os.path.exists(os.path.join(base, target)):
                missing.append(f"{page}: link {target}")
        for target in set(re.findall(r"`((?:docs|sweeps|configs)/[\w./-]+\.(?:md|yaml|png|gif))`", text)):
            if not os.path.exists(os.path.join(ROOT, target)):
                missing.append(f"{page}: names {target}")
    assert not missing, "\n".join(missing)
