"""Regenerate ``docs/config.md``: ``python -m quadjax.cli.docs [PATH]``."""

import sys
from pathlib import Path

from ._docgen import field_table

if __name__ == "__main__":
    path = Path(sys.argv[1] if len(sys.argv) > 1 else "docs/config.md")
    path.write_text(field_table())
    print(f"wrote {path}")
