"""Generate the API reference: one page per module of ``twin/``, and its navigation.

Run by the mkdocs-gen-files plugin at every ``mkdocs build`` or ``mkdocs serve``.
The pages are generated from the file tree, so a module that is added, moved or
renamed is in the reference at the next build without editing anything here:

* every ``*.py`` file under ``twin/`` is one page, ``::: twin.package.module``;
* a package (a folder with ``__init__.py``) is the page ``reference/<path>/index.md``;
* ``__main__.py`` is skipped (it only runs the command line);
* a module ``x.py`` next to a package ``x/`` is skipped: Python imports the package;
* a folder without ``__init__.py`` (data such as ``twin/configs/``), and
  everything under it, is not a package and is skipped.

The navigation is written as ``reference/SUMMARY.md`` for mkdocs-literate-nav.
"""

from __future__ import annotations

from pathlib import Path

import mkdocs_gen_files

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = "twin"


def _modules(package_dir: Path):
    """(module path parts, source file) for every importable module under ``package_dir``."""
    for path in sorted(package_dir.rglob("*.py")):
        rel = path.relative_to(ROOT)
        parts = list(rel.with_suffix("").parts)
        # Every folder from the package root down must be a package.
        folders = [ROOT.joinpath(*rel.parts[:i]) for i in range(1, len(rel.parts))]
        if not all((folder / "__init__.py").is_file() for folder in folders):
            continue
        if "__pycache__" in parts or any(not p.isidentifier() for p in parts):
            continue
        if parts[-1] == "__main__":
            continue
        if parts[-1] == "__init__":
            parts = parts[:-1]
        elif path.with_suffix("").is_dir() and (path.with_suffix("") / "__init__.py").is_file():
            continue  # shadowed by the package of the same name
        yield tuple(parts), path


nav = mkdocs_gen_files.Nav()
for parts, path in _modules(ROOT / PACKAGE):
    is_package = path.name == "__init__.py"
    doc = Path(*parts, "index.md") if is_package else Path(*parts).with_suffix(".md")
    nav[parts] = doc.as_posix()
    with mkdocs_gen_files.open(Path("reference", doc), "w") as page:
        page.write(f"::: {'.'.join(parts)}\n")
    mkdocs_gen_files.set_edit_path(Path("reference", doc), path.relative_to(ROOT))

with mkdocs_gen_files.open("reference/SUMMARY.md", "w") as summary:
    summary.writelines(nav.build_literate_nav())
