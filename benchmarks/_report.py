"""Writing a benchmark's generated block into a report that also holds written text.

The block sits between two HTML comments; a rerun replaces only the block, so
the analysis around it survives. A report without the markers gets the block
appended.
"""

from __future__ import annotations

from pathlib import Path


def markers(name: str) -> tuple[str, str]:
    return f"<!-- {name}: begin -->", f"<!-- {name}: end -->"


def write_block(path: Path, name: str, block: str, title: str) -> Path:
    """Put ``block`` between ``name``'s markers in ``path`` (created with ``title``)."""
    begin, end = markers(name)
    block = f"{begin}\n{block.strip()}\n{end}"
    text = path.read_text() if path.exists() else f"# {title}\n\n"
    if begin in text and end in text:
        text = text[:text.index(begin)] + block + text[text.index(end) + len(end):]
    else:
        text = text.rstrip("\n") + "\n\n" + block + "\n"
    path.write_text(text)
    return path
