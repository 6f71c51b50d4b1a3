"""Regenerate ``docs/config.md`` (and the vehicle table of ``docs/vehicles.md``):
``python -m quadjax.cli.docs [PATH]``."""

import sys
from pathlib import Path

from ._docgen import field_table, refresh_vehicle_doc

if __name__ == "__main__":
    path = Path(sys.argv[1] if len(sys.argv) > 1 else "docs/config.md")
    path.write_text(field_table())
    print(f"wrote {path}")
    if len(sys.argv) <= 1:
        vpath = Path("docs/vehicles.md")
        vpath.write_text(refresh_vehicle_doc(vpath.read_text()))
        print(f"wrote {vpath}")
