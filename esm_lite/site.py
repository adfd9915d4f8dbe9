"""A static site to read on a laptop or publish as a course site:

    python -m esm_lite site --out site/      # then open site/index.html

README.md becomes ``index.html``; every results page (``docs/results/*.md``) and every executed
notebook (``notebooks/executed/*.ipynb``, with its figures) becomes an HTML page at the same path,
and so does every other Markdown file or notebook they link to. Files they link to or show
(figures, CSVs, code) are copied beside them, so every relative link of the repository works
unchanged in the site, with ``.md`` and ``.ipynb`` read as ``.html``. A link to a folder, which a
static site cannot show, is kept as its text. ``check`` lists every link or image of the built
site that points at nothing; ``build`` refuses to finish with one. Markdown is rendered by mistune
and notebooks by nbconvert's HTML export (both pinned in environment.txt); the notebooks' formulas are typeset
by MathJax, which nbconvert's pages load from its CDN, so offline they show as LaTeX source.
"""
from __future__ import annotations

import html
import re
import shutil
from pathlib import Path
from urllib.parse import unquote, urlsplit

REPO = Path(__file__).resolve().parents[1]
# what the site always holds, besides what these link to
ROOTS = ("README.md", "docs/results/*.md", "notebooks/executed/*.ipynb")
_ATTR = re.compile(r"""(\b(?:href|src)=)(["'])(.*?)\2""")
_STYLE = """body{font-family:system-ui,sans-serif;max-width:60rem;margin:2rem auto;padding:0 1rem;line-height:1.5}
nav{border-bottom:1px solid #ccc;padding-bottom:.5rem;margin-bottom:1rem}nav a{margin-right:1rem}
table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:.2rem .5rem}img{max-width:100%}
code,pre{background:#f5f5f5}pre{padding:.5rem;overflow-x:auto}"""


def _local(target: str) -> bool:
    """A link into the repository: not a URL, an anchor, a mail address or an inline image."""
    return bool(target) and not re.match(r"^([a-zA-Z][a-zA-Z0-9+.-]*:|#|//)", target)


def _page_name(path: Path) -> Path:
    """Where a source file's page lies in the site, relative to its root."""
    if path.name == "README.md" and path.parent == Path("."):
        return Path("index.html")
    if path.suffix in (".md", ".ipynb"):
        return path.with_suffix(".html")
    return path


def _markdown_html(text: str) -> str:
    import mistune

    return mistune.create_markdown(escape=False, plugins=["table", "strikethrough", "url"])(text)


def _notebook_html(path: Path) -> str:
    import nbformat
    from nbconvert import HTMLExporter

    body, _ = HTMLExporter(template_name="lab").from_notebook_node(nbformat.read(path, as_version=4))
    return body


def _wrap(title: str, body: str, depth: int) -> str:
    up = "../" * depth
    nav = (f'<nav><a href="{up}index.html">ESM-lite</a><a href="{up}docs/results/index.html">Results</a>'
           f'<a href="{up}notebooks/executed/index.html">Notebooks</a></nav>')
    return (f"<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>{html.escape(title)}</title>"
            f"<style>{_STYLE}</style></head><body>{nav}\n{body}\n</body></html>\n")


def _listing(title: str, pages: list[Path], here: Path) -> str:
    items = "".join(f'<li><a href="{p.relative_to(here)}">{html.escape(p.stem)}</a></li>' for p in sorted(pages))
    return f"<h1>{html.escape(title)}</h1><ul>{items}</ul>"


class Site:
    """One build: ``root`` is the repository, ``out`` the site folder."""

    def __init__(self, out: str | Path, root: str | Path = REPO):
        self.root, self.out = Path(root).resolve(), Path(out).resolve()
        self.todo: list[Path] = []
        self.done: set[Path] = set()

    def _queue(self, rel: Path) -> None:
        if rel not in self.done and rel not in self.todo:
            self.todo.append(rel)

    def _relink(self, page: str, source: Path) -> str:
        """Each local link of ``page`` (rendered from ``source``, relative to the root) read as
        the site's page of its target, which is queued; a folder link is kept as its text."""
        def fix(m):
            target = unquote(m.group(3))
            if not _local(target):
                return m.group(0)
            parts = urlsplit(target)
            rel = Path(*(source.parent / parts.path).parts) if parts.path else source
            full = (self.root / rel).resolve()
            if parts.path and (full == self.root or self.root in full.parents) and full.is_dir():
                return f'{m.group(1)}{m.group(2)}#{m.group(2)} data-folder="{html.escape(target)}"'
            if parts.path and (self.root in full.parents) and full.is_file():
                rel = full.relative_to(self.root)
                self._queue(rel)
                new = Path(_page_name(rel)).as_posix()
                here = _page_name(source).parent
                link = Path(*([".."] * len(here.parts)), new).as_posix() if here.parts else new
                return f"{m.group(1)}{m.group(2)}{link}{'#' + parts.fragment if parts.fragment else ''}{m.group(2)}"
            return m.group(0)  # points at nothing: ``check`` reports it
        return _ATTR.sub(fix, page)

    def _render(self, rel: Path) -> None:
        src, dest = self.root / rel, self.out / _page_name(rel)
        dest.parent.mkdir(parents=True, exist_ok=True)
        depth = len(_page_name(rel).parent.parts)
        if rel.suffix == ".md":
            text = src.read_text()
            title = next((line.lstrip("# ") for line in text.splitlines() if line.startswith("#")), rel.stem)
            dest.write_text(_wrap(title, self._relink(_markdown_html(text), rel), depth))
        elif rel.suffix == ".ipynb":
            dest.write_text(self._relink(_notebook_html(src), rel))
        else:
            shutil.copyfile(src, dest)

    def build(self) -> list[Path]:
        """Render every root page and everything it links to; returns the pages written."""
        for pattern in ROOTS:
            for path in sorted(self.root.glob(pattern)):
                self._queue(path.relative_to(self.root))
        if not self.todo:
            raise FileNotFoundError(f"nothing to build under {self.root}: no {', '.join(ROOTS)}")
        while self.todo:
            rel = self.todo.pop(0)
            self.done.add(rel)
            self._render(rel)
        for folder, title in (("docs/results", "Results pages"), ("notebooks/executed", "Notebooks (reading edition)")):
            pages = [self.out / _page_name(p) for p in self.done if p.parent == Path(folder) and p.suffix in (".md", ".ipynb")]
            index = self.out / folder / "index.html"
            index.parent.mkdir(parents=True, exist_ok=True)
            index.write_text(_wrap(title, _listing(title, pages, index.parent), len(Path(folder).parts)))
        return sorted(self.out / _page_name(p) for p in self.done)


def check(out: str | Path) -> list[str]:
    """Every local link or image of the site's HTML pages whose target does not exist."""
    out = Path(out)
    problems = []
    for page in sorted(out.rglob("*.html")):
        for m in _ATTR.finditer(page.read_text()):
            target = unquote(m.group(3))
            if not _local(target):
                continue
            path = urlsplit(target).path
            if path and not (page.parent / path).resolve().exists():
                problems.append(f"{page.relative_to(out)}: {target} does not exist")
    return problems


def build(out: str | Path, root: str | Path = REPO) -> list[Path]:
    """Build the site into ``out`` (emptied first) and check its links; a broken one is an error."""
    out = Path(out)
    if out.exists():
        if not (out / "index.html").exists() and any(out.iterdir()):
            raise ValueError(f"{out} exists and is not a site built here (no index.html): choose another --out")
        shutil.rmtree(out)
    pages = Site(out, root).build()
    problems = check(out)
    if problems:
        raise ValueError("the site has links that point at nothing (fix them in the sources):\n  " + "\n  ".join(problems))
    return pages
