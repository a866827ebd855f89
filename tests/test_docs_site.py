"""The documentation site's configuration: every page is in the nav and every nav entry exists."""

import importlib.util
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CONFIG = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")


def _nav_pages() -> list[str]:
    nav = CONFIG.split("\nnav:\n", 1)[1]
    return re.findall(r":\s+(\S+\.md)\s*$", nav, re.M)


def test_every_page_is_in_the_nav_and_every_nav_entry_exists():
    pages = {str(p.relative_to(ROOT / "docs")) for p in (ROOT / "docs").rglob("*.md") if "_hooks" not in p.parts}
    nav = _nav_pages()
    assert len(nav) == len(set(nav)), "a page is listed twice in mkdocs.yml"
    assert set(nav) == pages, f"not in the nav: {sorted(pages - set(nav))}; missing files: {sorted(set(nav) - pages)}"


def test_api_pages_cover_every_subpackage():
    packages = {p.parent.name for p in (ROOT / "src" / "mvsblocks").glob("*/__init__.py")}
    text = "\n".join(p.read_text(encoding="utf-8") for p in (ROOT / "docs" / "api").glob("*.md"))
    documented = set(re.findall(r"^::: mvsblocks\.(\w+)", text, re.M))
    assert packages <= documented, f"undocumented subpackages: {sorted(packages - documented)}"


# --- the site works offline from disk: docs/_hooks/offline.py and the settings that go with it ---------------

HOOK = ROOT / "docs" / "_hooks" / "offline.py"


def _offline_hook():
    """docs/_hooks/offline.py as a module (it needs the docs extra: mkdocs and latex2mathml)."""
    pytest.importorskip("latex2mathml")
    pytest.importorskip("mkdocs")
    spec = importlib.util.spec_from_file_location("docs_offline_hook", HOOK)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _config() -> dict:
    yaml = pytest.importorskip("yaml")
    return yaml.safe_load(CONFIG)


def test_the_config_builds_a_site_that_opens_from_disk():
    config = _config()
    assert config["use_directory_urls"] is False
    assert "offline" in config["plugins"] and "search" in config["plugins"]
    assert (ROOT / config["hooks"][0]).resolve() == HOOK
    arithmatex = next(e for e in config["markdown_extensions"] if isinstance(e, dict) and "pymdownx.arithmatex" in e)
    assert arithmatex["pymdownx.arithmatex"]["generic"] is True  # the output the hook converts
    assets = [*config.get("extra_javascript", []), *config.get("extra_css", []), *config["extra"]["polyfills"]]
    assert not [a for a in assets if re.match(r"(https?:)?//", str(a))], assets
    # a local polyfill named iframe-worker, or the offline plugin adds one from a CDN
    assert any("iframe-worker" in a and (ROOT / "docs" / a).is_file() for a in config["extra"]["polyfills"])
    assert config["theme"]["font"] is False  # no web fonts


def _page_html(markdown_text: str) -> str:
    markdown = pytest.importorskip("markdown")
    return markdown.markdown(
        markdown_text,
        extensions=["pymdownx.arithmatex", "pymdownx.superfences", "attr_list", "tables", "admonition"],
        extension_configs={"pymdownx.arithmatex": {"generic": True}},
    )


def test_every_equation_of_the_docs_renders_to_mathml():
    hook = _offline_hook()
    counts = {}
    for page in sorted((ROOT / "docs").rglob("*.md")):
        html = _page_html(page.read_text(encoding="utf-8"))
        marked = len(re.findall(r'class="arithmatex"', html))
        rendered = hook.render_math(html)  # raises MathError on TeX it cannot convert in full
        assert rendered.count("<math ") == marked, page
        assert "\\(" not in re.sub(r"<(pre|code)\b.*?</\1>", "", rendered, flags=re.S), page
        counts[page.relative_to(ROOT / "docs").as_posix()] = marked
    blocks = {name: n for name, n in counts.items() if name.startswith("blocks/")}
    assert len(blocks) == 7 and all(n >= 1 for n in blocks.values()), blocks  # every block page has an equation


def test_a_sized_delimiter_command_converts_and_unknown_tex_is_an_error():
    hook = _offline_hook()
    floor = hook.tex_to_mathml(r"\Big\lfloor x \Big\rfloor", display=True)
    assert "\\" not in floor and "⌊" in floor and "⌋" in floor and 'display="block"' in floor
    spaced = hook.tex_to_mathml(r"a\!b\;c", display=False)
    assert "mathspace" not in spaced and 'width="0.278em"' in spaced
    with pytest.raises(hook.MathError, match=r"\\notacommand"):
        hook.tex_to_mathml(r"x + \notacommand{y}", display=False)
    with pytest.raises(hook.MathError):
        hook.render_math(r'<div class="arithmatex">\[ \frac{1}{ \]</div>')


def test_the_site_check_finds_what_breaks_offline(tmp_path):
    hook = _offline_hook()
    (tmp_path / "search").mkdir()
    page = '<link rel="stylesheet" href="{css}"><a href="{link}">x</a><p>{math}</p>'
    good = page.format(css="assets/main.css", link="blocks/rem.html#top", math='<span class="arithmatex"><math>')
    (tmp_path / "index.html").write_text(good)
    assert hook.site_problems(tmp_path) == [
        "search/search_index.js is missing: search from file:// needs the offline plugin"
    ]
    (tmp_path / "search" / "search_index.js").write_text("var __index = {}")
    assert hook.site_problems(tmp_path) == []
    bad = page.format(css="https://cdn.example/x.css", link="../blocks/", math=r'<span class="arithmatex">\(x\)</span>')
    (tmp_path / "bad.html").write_text(bad)
    problems = hook.site_problems(tmp_path)
    assert len(problems) == 3 and all(p.startswith("bad.html: ") for p in problems), problems
    assert "another host: https://cdn.example/x.css" in problems[0] and "links to folders" in problems[1]


def test_a_small_site_built_with_the_real_config_works_offline(tmp_path):
    """Two pages through mkdocs with mkdocs.yml's theme, extensions, hooks and search (the API pages left out)."""
    hook = _offline_hook()
    from mkdocs.commands.build import build
    from mkdocs.config import load_config

    docs = tmp_path / "docs"
    (docs / "blocks").mkdir(parents=True)
    (docs / "index.md").write_text("# Home\n\nSee [the REM page](blocks/rem.md) and [home](index.md).\n")
    (docs / "blocks" / "rem.md").write_text(
        "# REM\n\nInline $C \\in (0, 1)$ and\n\n$$\n\\hat{L} = \\sum_j L_j P_j\n$$\n"
    )
    (docs / "javascripts").mkdir()
    (docs / "javascripts" / "iframe-worker.js").write_bytes(
        (ROOT / "docs" / "javascripts" / "iframe-worker.js").read_bytes()
    )
    site = tmp_path / "site"
    config = load_config(
        config_file=str(ROOT / "mkdocs.yml"),
        docs_dir=str(docs),
        site_dir=str(site),
        nav=[{"Home": "index.md"}, {"REM": "blocks/rem.md"}],
        plugins=["search", "offline"],
        strict=True,
    )
    build(config)  # the hook's on_post_build raises on any problem; check again here, and what it looks at
    assert hook.site_problems(site) == []
    assert (site / "search" / "search_index.js").read_text(encoding="utf-8").startswith("var __index = ")
    rem = (site / "blocks" / "rem.html").read_text(encoding="utf-8")
    assert rem.count("<math ") == 2 and 'display="block"' in rem
    index = (site / "index.html").read_text(encoding="utf-8")
    assert 'href="blocks/rem.html"' in index
    assert '<script src="javascripts/iframe-worker.js">' in index
