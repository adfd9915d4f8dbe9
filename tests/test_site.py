"""The reading site (``python -m esm_lite site``): built on a small repository, every internal
link and image it references exists, and a broken one is refused."""
import nbformat
import pytest

from esm_lite import site


def small_repo(root, broken=False):
    (root / "docs/results").mkdir(parents=True)
    (root / "notebooks/executed").mkdir(parents=True)
    (root / "data/figures").mkdir(parents=True)
    (root / "data/figures/fig2.png").write_bytes(b"\x89PNG\r\n\x1a\n")
    (root / "data/runs").mkdir()
    (root / "README.md").write_text(
        "# Demo\n\nRead [Fig. 2](docs/results/fig2.md#result), the [lesson](notebooks/executed/01_demo.ipynb), "
        "the [runs](data/runs/) and [a site](https://example.org).\n\n![fig](data/figures/fig2.png)\n")
    (root / "docs/results/fig2.md").write_text(
        "# Fig. 2\n\n| a | b |\n|---|---|\n| 1 | 2 |\n\n![fig](../../data/figures/fig2.png) "
        f"[back](../../README.md) [{'gone' if broken else 'fine'}](../../data/{'missing' if broken else 'figures/fig2'}.png)\n")
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_markdown_cell("# 01\n\nSee [the page](../../docs/results/fig2.md)."),
                nbformat.v4.new_code_cell("1 + 1")]
    nbformat.write(nb, root / "notebooks/executed/01_demo.ipynb")


def test_the_site_has_every_page_and_every_link_resolves(tmp_path):
    small_repo(tmp_path / "repo")
    pages = site.build(tmp_path / "site", root=tmp_path / "repo")
    out = tmp_path / "site"
    names = {p.relative_to(out).as_posix() for p in pages}
    assert {"index.html", "docs/results/fig2.html", "notebooks/executed/01_demo.html", "data/figures/fig2.png"} <= names
    assert site.check(out) == []
    index = (out / "index.html").read_text()
    assert 'href="docs/results/fig2.html#result"' in index and 'href="https://example.org"' in index
    assert 'href="#" data-folder="data/runs/"' in index  # a folder link is kept as its text
    assert "<table>" in (out / "docs/results/fig2.html").read_text()  # Markdown tables rendered
    assert 'href="../../docs/results/fig2.html"' in (out / "notebooks/executed/01_demo.html").read_text()
    assert (out / "docs/results/index.html").exists() and (out / "notebooks/executed/index.html").exists()


def test_a_broken_link_is_refused_with_its_page(tmp_path):
    small_repo(tmp_path / "repo", broken=True)
    with pytest.raises(ValueError, match=r"docs/results/fig2.html: \.\./\.\./data/missing.png does not exist"):
        site.build(tmp_path / "site", root=tmp_path / "repo")


def test_a_folder_that_is_no_site_is_not_emptied(tmp_path):
    small_repo(tmp_path / "repo")
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine/notes.txt").write_text("keep")
    with pytest.raises(ValueError, match="not a site"):
        site.build(tmp_path / "mine", root=tmp_path / "repo")
    assert (tmp_path / "mine/notes.txt").read_text() == "keep"
