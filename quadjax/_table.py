"""Result tables: ``SweepResult`` (a sweep's or robustness study's rows) and its exports
to CSV, pandas, polars, Arrow and Parquet.

The column names are the ones used everywhere (``quadjax._metrics.METRIC_COLUMNS``):
``mechanism, member, <swept keys>, <METRIC_COLUMNS>, status``.  pandas, polars and
pyarrow are optional (the ``quadjax[tables]`` extra) and imported only when asked for.
"""

from __future__ import annotations

import csv
import dataclasses
import importlib
import io
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["SweepResult", "require"]


def require(module: str, what: str):
    """Import ``module`` for ``what``, or an ImportError naming the ``quadjax[tables]`` extra."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        top = module.split(".")[0]
        raise ImportError(f"{what} needs {top}, which is not installed: pip install 'quadjax[tables]' "
                          f"(or pip install {top})") from exc


def _column_array(values: list) -> np.ndarray:
    """One column with its natural type: str, int64 or float64."""
    if all(isinstance(v, str) for v in values):
        return np.asarray(values, dtype=str)
    if all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in values):
        return np.asarray(values, dtype=np.int64)
    return np.asarray(values, dtype=np.float64)


@dataclasses.dataclass
class SweepResult:
    """The sweep table: one row per (mechanism, member).

    ``column(name)`` is one column as an array; ``to_dict()`` every column typed (str,
    int64 or float64); ``to_pandas()``, ``to_polars()``, ``to_arrow()``, ``to_parquet(path)``
    and ``to_csv()`` export it.  ``fail_time`` is ``inf`` for a member that never
    diverged; ``fail_reason`` names the failed criterion (``"none"`` if none).
    """

    columns: list[str]
    rows: list[list[Any]]
    path: Path | None = None

    def column(self, name: str) -> np.ndarray:
        i = self.columns.index(name)
        return np.asarray([r[i] for r in self.rows])

    def to_dict(self) -> dict[str, np.ndarray]:
        """``{column: 1-D array}`` in column order (strings, int64 or float64)."""
        return {c: _column_array([r[i] for r in self.rows]) for i, c in enumerate(self.columns)}

    def to_csv(self) -> str:
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(self.columns)
        for r in self.rows:
            w.writerow([repr(float(x)) if isinstance(x, (float, np.floating)) else x for x in r])
        return buf.getvalue()

    def to_pandas(self):
        """A ``pandas.DataFrame`` (needs pandas: ``quadjax[tables]``)."""
        pd = require("pandas", "SweepResult.to_pandas")
        return pd.DataFrame(self.to_dict(), columns=list(self.columns))

    def to_polars(self):
        """A ``polars.DataFrame`` (needs polars: ``quadjax[tables]``)."""
        pl = require("polars", "SweepResult.to_polars")
        return pl.DataFrame({c: v for c, v in self.to_dict().items()})

    def to_arrow(self):
        """A ``pyarrow.Table`` (needs pyarrow: ``quadjax[tables]``)."""
        pa = require("pyarrow", "SweepResult.to_arrow")
        cols = self.to_dict()
        return pa.table({c: (pa.array(v.tolist(), type=pa.string()) if v.dtype.kind == "U" else pa.array(v))
                         for c, v in cols.items()})

    def parquet_bytes(self) -> bytes:
        """The table as a Parquet file's bytes (needs pyarrow: ``quadjax[tables]``)."""
        pq = require("pyarrow.parquet", "SweepResult.to_parquet")
        pa = require("pyarrow", "SweepResult.to_parquet")
        sink = pa.BufferOutputStream()
        pq.write_table(self.to_arrow(), sink)
        return sink.getvalue().to_pybytes()

    def to_parquet(self, path: str | Path) -> Path:
        """Write the table as Parquet to ``path`` (needs pyarrow: ``quadjax[tables]``)."""
        path = Path(path)
        path.write_bytes(self.parquet_bytes())
        return path
