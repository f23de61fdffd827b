"""Copy into the site what the pages show but the repository keeps outside ``docs/``.

Run by the mkdocs-gen-files plugin at every build. MkDocs serves only files under
``docs/``, while the figures live where the commands that make them write them
(``renders/``, ``policies/``) and the changelog at the repository's top. Copying
them at build time keeps one file in the repository for each:

* every ``*.png`` under ``renders/`` and ``policies/``, at the same relative path
  (a page in ``docs/`` shows ``renders/cell.png`` as ``renders/cell.png``);
* ``CHANGELOG.md`` as the page ``changelog.md``.
"""

from __future__ import annotations

from pathlib import Path

import mkdocs_gen_files

ROOT = Path(__file__).resolve().parent.parent

for folder in ("renders", "policies"):
    for path in sorted((ROOT / folder).rglob("*.png")):
        rel = path.relative_to(ROOT)
        with mkdocs_gen_files.open(rel.as_posix(), "wb") as out:
            out.write(path.read_bytes())

changelog = ROOT / "CHANGELOG.md"
if changelog.is_file():
    with mkdocs_gen_files.open("changelog.md", "w") as out:
        out.write(changelog.read_text(encoding="utf-8"))
    mkdocs_gen_files.set_edit_path("changelog.md", "../CHANGELOG.md")
