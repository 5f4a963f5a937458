"""The README as a reader follows it: every link within it leads to a heading."""

from __future__ import annotations

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def github_slug(heading: str) -> str:
    """A heading's anchor as GitHub makes it: lower case, punctuation dropped, spaces
    to hyphens (backticks and the like go; hyphens and underscores stay)."""
    text = heading.strip().lower().replace("`", "")
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def test_every_link_within_the_readme_leads_to_a_heading() -> None:
    text = README.read_text()
    outside_code = re.sub(r"```.*?```", "", text, flags=re.S)
    headings = re.findall(r"^#{1,6} (.+)$", outside_code, re.M)
    anchors = {github_slug(heading) for heading in headings}
    links = set(re.findall(r"\]\(#([^)]+)\)", outside_code))
    assert links, "the README links within itself"
    assert links <= anchors, sorted(links - anchors)
    assert github_slug("The seed's table") == "the-seeds-table"
    assert github_slug("Set-up: two commands") == "set-up-two-commands"
