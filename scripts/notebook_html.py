"""Execute notebooks/paper_reproduction.ipynb at full size with static (matplotlib) figures
and write the executed copy as docs/study/paper_reproduction.html.

    .venv/bin/python scripts/notebook_html.py

The committed notebook carries no outputs (tests/test_notebooks.py); this HTML is the
executed document (a plain page: markdown cells, code, and the outputs: text, tables and the
figures as PNG). Needs nbclient, markdown and the venv's python3 kernel.
"""

from __future__ import annotations

import html
import os
import sys
from pathlib import Path

import markdown
import nbformat
from nbclient import NotebookClient

ROOT = Path(__file__).resolve().parents[1]


_STYLE = """
body { font-family: sans-serif; max-width: 70em; margin: 2em auto; line-height: 1.45; }
pre { background: #f6f6f6; padding: 0.6em; overflow-x: auto; font-size: 0.85em; }
pre.out { background: #fff; border-left: 3px solid #ccc; }
table { border-collapse: collapse; font-size: 0.8em; margin: 0.5em 0; }
td, th { border: 1px solid #ddd; padding: 2px 6px; vertical-align: top; }
img { max-width: 100%; }
"""


def _output(out) -> str:
    kind = out.get("output_type")
    if kind == "stream":
        return f'<pre class="out">{html.escape(out.get("text", ""))}</pre>'
    if kind == "error":
        return f'<pre class="out">{html.escape(out.get("ename", ""))}: ' \
               f'{html.escape(out.get("evalue", ""))}</pre>'
    data = out.get("data", {})
    if "image/png" in data:
        return f'<img src="data:image/png;base64,{data["image/png"]}">'
    if "text/html" in data:
        return data["text/html"]
    if "text/plain" in data:
        return f'<pre class="out">{html.escape(data["text/plain"])}</pre>'
    return ""


def to_html(nb) -> str:
    """The executed notebook as one self-contained page."""
    parts = [f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>Reproducing "
             f"Colebank &amp; Chesler</title><style>{_STYLE}</style></head><body>"]
    for cell in nb.cells:
        if cell.cell_type == "markdown":
            parts.append(markdown.markdown(cell.source, extensions=["tables"]))
        elif cell.cell_type == "code":
            parts.append(f"<pre>{html.escape(cell.source)}</pre>")
            parts.extend(_output(o) for o in cell.get("outputs", []))
    parts.append("</body></html>")
    return "\n".join(parts)


def main() -> int:
    os.environ.setdefault("JUPYTER_PLATFORM_DIRS", "1")
    nb = nbformat.read(ROOT / "notebooks" / "paper_reproduction.ipynb", as_version=4)
    for cell in nb.cells:
        if cell.cell_type == "code" and "parameters" in cell.metadata.get("tags", []):
            cell.source = 'QUICK = False\nBACKEND = "matplotlib"'
            break
    NotebookClient(nb, timeout=900, kernel_name="python3",
                   resources={"metadata": {"path": str(ROOT / "notebooks")}}).execute()
    out = ROOT / "docs" / "study" / "paper_reproduction.html"
    out.write_text(to_html(nb), encoding="utf-8")
    print(f"{out.relative_to(ROOT)}: {out.stat().st_size / 1e6:.1f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
