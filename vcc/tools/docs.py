"""The schema tables of jobs/README.md, rendered from the job schemas (vcc.chamber.job, vcc.element.job).

``python -m vcc.tools.docs`` rewrites the tables in place between their markers; ``tests/chamber/test_config.py`` fails
when the file's tables differ from what this renders (so the README cannot drift from the code).
"""
from __future__ import annotations

import re
import sys
from pathlib import Path

from vcc.chamber.job import SCHEMA as CHAMBER_SCHEMA
from vcc.element.job import SCHEMA as TRIAXIAL_SCHEMA
from vcc.schema import schema_markdown

JOBS_README = Path(__file__).resolve().parents[2] / "jobs" / "README.md"


def tables() -> dict[str, str]:
    """{marker name: markdown table} of every job schema."""
    return {"chamber": schema_markdown(CHAMBER_SCHEMA),
            "triaxial": schema_markdown(TRIAXIAL_SCHEMA, top_level=(
                ("name", "string", "file name", "job name (the output files' prefix)"),
                ("description", "string", '""', "free text")))}


def _block(name: str) -> re.Pattern:
    return re.compile(rf"(<!-- schema:{name} .*?-->\n)(.*?)(<!-- /schema:{name} -->)", re.S)


def read_tables(text: str) -> dict[str, str | None]:
    """The tables between the markers of ``text`` (None where a marker pair is missing)."""
    out = {}
    for name in tables():
        m = _block(name).search(text)
        out[name] = m.group(2) if m else None
    return out


def render(text: str) -> str:
    """``text`` with every table between its markers replaced by the rendered one."""
    for name, table in tables().items():
        pat = _block(name)
        if not pat.search(text):
            raise ValueError(f"{JOBS_README}: no '<!-- schema:{name} ... -->' ... '<!-- /schema:{name} -->' markers")
        text = pat.sub(lambda m: m.group(1) + table + m.group(3), text)
    return text


def main(argv=None) -> int:
    path = Path(argv[0]) if argv else JOBS_README
    path.write_text(render(path.read_text(encoding="utf-8")), encoding="utf-8")
    print(f"wrote the schema tables of {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
