"""Result tables: ``SweepResult`` (a sweep's or robustness study's rows) and its exports
to CSV, pandas, polars, Arrow and Parquet.

The column names are the ones used everywhere, the metrics' (``Metrics.columns``;
``metric_columns()`` for the registered metrics): ``mechanism, member, <swept keys>,
<metric columns>, fail_time, fail_reason, status``.  pandas, polars and
pyarrow are optional (the ``quadjax[tables]`` extra) and imported only when asked for.

How each column ranks members is defined here, once (``INDEX_DIRECTIONS``,
``check_index``, ``ranking_cost``), and used by every reduction of a study (``best.md``,
the console summaries, the heatmaps and ECDFs): a diverged member's indices cover only
``[t0, fail_time)``, so they are never compared with a healthy member's.  Whether a member
diverged is read from its ``status`` (``"ok"`` / ``"diverged"``), never from its values.
"""

from __future__ import annotations

import csv
import dataclasses
import importlib
import io
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..core._errors import ConfigError
from ..core._metrics import default_metrics, index_fields

__all__ = [
    "SweepResult",
    "require",
    "INDEX_DIRECTIONS",
    "index_directions",
    "check_index",
    "ranking_cost",
    "rank_members",
    "healthy",
]


def index_directions(metrics=None) -> dict[str, str]:
    """How each rankable column orders members, from the metrics' fields (``Field.better``;
    default: the registered metrics): ``"min"`` (smaller is better: the L2 indices, the
    position RMS, the largest angle, the saturated fraction; a diverged member is worse than
    every healthy one) or ``"max"``; and ``fail_time`` ``"max"`` (inf for a member that never
    diverged, so the healthy members come first and then the latest failures)."""
    out = {c: f.better for f in index_fields(default_metrics() if metrics is None else metrics) for c in f.columns}
    out["fail_time"] = "max"
    return out


class _Directions(Mapping):
    """``index_directions()`` read live, so that a metric registered later ranks too."""

    def __getitem__(self, k):
        return index_directions()[k]

    def __iter__(self):
        return iter(index_directions())

    def __len__(self):
        return len(index_directions())


#: Column -> ``"min"``/``"max"`` for the registered metrics (``index_directions``).
INDEX_DIRECTIONS: Mapping[str, str] = _Directions()
_REFUSED = {
    "fail_reason": "a failure criterion's name, not a number; rank by fail_time (latest failure best)",
    "status": "ok/diverged, not a number; rank by fail_time (latest failure best)",
    "mechanism": "a name, not an index",
    "member": "a member's number, not an index",
}


def check_index(index: str, option: str = "--index") -> str:
    """``index`` if members can be ranked by it (``INDEX_DIRECTIONS``), else the one-line
    ``ConfigError`` (``fail_reason``: a name, not a number)."""
    if index in INDEX_DIRECTIONS:
        return index
    why = _REFUSED.get(index, "unknown index")
    raise ConfigError(option, index, f"{why}: must be one of " + ", ".join(INDEX_DIRECTIONS))


def healthy(result, select=None) -> np.ndarray:
    """Boolean mask of the members whose ``status`` is ``"ok"`` (never diverged)."""
    ok = np.asarray(result.column("status")) == "ok"
    return ok if select is None else ok & np.asarray(select, bool)


def ranking_cost(index: str, values, ok) -> np.ndarray:
    """Smaller is better, comparable across all members: a ``"min"`` index where the member
    is healthy and +inf where it diverged (whatever its stored, truncated value), a
    ``"max"`` index (``success``) negated, +inf where diverged; for ``fail_time`` minus
    the failure time and -inf for a member that never diverged."""
    v, ok = np.asarray(values, dtype=np.float64), np.asarray(ok, bool)
    if check_index(index) == "fail_time":
        return np.where(ok, -np.inf, -v)
    if INDEX_DIRECTIONS[index] == "max":  # a larger-is-better index (success): healthy members by it
        return np.where(ok & ~np.isnan(v), -v, np.inf)
    return np.where(ok & ~np.isnan(v), v, np.inf)


def rank_members(result, index: str, select=None) -> np.ndarray:
    """Row numbers of ``result`` (``select``: a boolean row mask) best first by ``index``;
    ties keep the row order.  Under an index only the healthy members are ranked (a
    diverged member has no comparable value); under ``fail_time`` every member is."""
    sel = np.ones(len(result.rows), bool) if select is None else np.asarray(select, bool)
    ok = healthy(result)
    if check_index(index) != "fail_time":
        sel = sel & ok
    rows = np.nonzero(sel)[0]
    cost = ranking_cost(index, result.column(index).astype(float)[rows], ok[rows])
    return rows[np.argsort(cost, kind="stable")]


def require(module: str, what: str):
    """Import ``module`` for ``what``, or an ImportError naming the ``quadjax[tables]`` extra."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        top = module.split(".")[0]
        raise ImportError(
            f"{what} needs {top}, which is not installed: pip install 'quadjax[tables]' (or pip install {top})"
        ) from exc


def _column_array(values) -> np.ndarray:
    """One column with its natural type: str, int64 or float64."""
    if isinstance(values, np.ndarray) and values.dtype.kind in "Uif":
        kind = values.dtype.kind
        return values if kind == "U" else values.astype(np.int64 if kind == "i" else np.float64, copy=False)
    values = list(values)
    if all(isinstance(v, str) for v in values):
        return np.asarray(values, dtype=str)
    if all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in values):
        return np.asarray(values, dtype=np.int64)
    return np.asarray(values, dtype=np.float64)


#: Rows per block when the CSV is written (bounds the memory of the text).
CSV_BLOCK = 1 << 13


def _csv_text(col: np.ndarray) -> list:
    """A column as CSV fields: floats as Python's shortest round-trip ``repr``, integers
    and strings as they are (the csv module writes them with ``str``)."""
    return list(map(float.__repr__, col.tolist())) if col.dtype.kind == "f" else col.tolist()


@dataclasses.dataclass(init=False, eq=False)
class SweepResult:
    """The sweep table: one row per (mechanism, member), held as typed NumPy columns.

    ``column(name)`` is one column as an array (no copy); ``to_dict()`` every column typed
    (str, int64 or float64); ``to_pandas()``, ``to_polars()``, ``to_arrow()``,
    ``to_parquet(path)`` and ``to_csv()`` export it; ``rows`` is the table as Python
    lists (built on first use: for 10**6 members prefer the columns).  ``fail_time`` is
    ``inf`` for a member that never diverged; ``fail_reason`` names the failed criterion
    (``"none"`` if none).

    ``SweepResult(columns, rows)`` builds it from rows, ``SweepResult.from_columns(data)``
    from ``{name: 1-D array}`` (what the sweep does).
    """

    columns: list[str]
    data: dict[str, np.ndarray]
    path: Path | None = None

    def __init__(self, columns, rows=None, path: Path | None = None):
        self.columns, self.path = list(columns), path
        rows = [] if rows is None else rows
        self.data = {c: _column_array([r[i] for r in rows]) for i, c in enumerate(self.columns)}
        self._rows: list[list[Any]] | None = None

    @classmethod
    def from_columns(cls, data: dict[str, np.ndarray], path: Path | None = None) -> SweepResult:
        res = cls(list(data), None, path)
        res.data = {c: _column_array(np.asarray(v)) for c, v in data.items()}
        if len({len(v) for v in res.data.values()}) > 1:
            raise ValueError("SweepResult.from_columns: columns of different lengths")
        return res

    def __len__(self) -> int:
        return len(self.data[self.columns[0]]) if self.columns else 0

    @property
    def rows(self) -> list[list[Any]]:
        if self._rows is None:
            self._rows = [list(r) for r in zip(*(self.data[c].tolist() for c in self.columns))]
        return self._rows

    def column(self, name: str) -> np.ndarray:
        return self.data[name]

    def to_dict(self) -> dict[str, np.ndarray]:
        """``{column: 1-D array}`` in column order (strings, int64 or float64)."""
        return {c: self.data[c] for c in self.columns}

    def _csv_blocks(self):
        """The CSV text in blocks of ``CSV_BLOCK`` rows (``csv`` module, ``\\n`` line ends;
        floats as Python's ``repr``, integers and strings as they are)."""
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(self.columns)
        for lo in range(0, len(self), CSV_BLOCK):
            w.writerows(zip(*(_csv_text(self.data[c][lo : lo + CSV_BLOCK]) for c in self.columns)))
            yield buf.getvalue()
            buf.seek(0)
            buf.truncate()
        yield buf.getvalue()

    def to_csv(self) -> str:
        """The table as CSV text (see ``write_csv``)."""
        return "".join(self._csv_blocks())

    def write_csv(self, path: str | Path) -> Path:
        """Write the CSV to ``path`` whole or not at all (a temporary file, fsync-ed, renamed),
        block by block: the text of a 10**6-row table is never in memory at once."""
        path = Path(path)
        tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
        with open(tmp, "w", encoding="utf-8", newline="") as f:
            for block in self._csv_blocks():
                f.write(block)
            f.flush()
            os.fsync(f.fileno())
        tmp.replace(path)
        return path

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
        return pa.table(
            {c: pa.array(v, type=pa.string() if v.dtype.kind == "U" else None) for c, v in self.to_dict().items()}
        )

    def parquet_bytes(self) -> bytes:
        """The table as a Parquet file's bytes (needs pyarrow: ``quadjax[tables]``)."""
        pq = require("pyarrow.parquet", "SweepResult.to_parquet")
        pa = require("pyarrow", "SweepResult.to_parquet")
        sink = pa.BufferOutputStream()
        pq.write_table(self.to_arrow(), sink)
        return sink.getvalue().to_pybytes()

    def to_parquet(self, path: str | Path) -> Path:
        """Write the table as Parquet to ``path``, whole or not at all (a temporary file,
        renamed; needs pyarrow: ``quadjax[tables]``)."""
        pq = require("pyarrow.parquet", "SweepResult.to_parquet")
        path = Path(path)
        tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
        pq.write_table(self.to_arrow(), tmp)
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        tmp.replace(path)
        return path


def quantile(values, q: float) -> float:
    """The ``q`` quantile (linear interpolation) of the non-NaN ``values``, +inf values
    included: +inf when the quantile falls on or next to one (a conservative quantile of
    a set holding diverged runs as +inf); NaN when there is no value."""
    v = np.sort(np.asarray(values, float)[~np.isnan(np.asarray(values, float))])
    if not v.size:
        return float("nan")
    pos = q * (v.size - 1)
    lo, hi = int(np.floor(pos)), int(np.ceil(pos))
    if np.isinf(v[hi]) or np.isinf(v[lo]):
        return float(v[hi]) if np.isinf(v[hi]) else float(v[lo])
    return float(v[lo] + (v[hi] - v[lo]) * (pos - lo))


def quantile_summary(values, qs: Sequence[float] = (0.1, 0.5, 0.9)) -> dict:
    """``{"n", "n_inf", "mean", "p10", "p50", "p90", ...}`` of the non-NaN ``values``.  A +inf
    value (a diverged run's index) counts as worse than every finite one: the quantiles
    are conservative (+inf once more than ``1 - q`` of the values are +inf) and so is the
    mean; ``n_inf`` says how many there are.  NaN where there is no value."""
    v = np.asarray(values, float)
    v = v[~np.isnan(v)]
    out = {"n": int(v.size), "n_inf": int(np.sum(v == np.inf)), "mean": float(v.mean()) if v.size else float("nan")}
    for q in qs:
        out[f"p{round(100 * q):d}"] = quantile(v, q)
    return out
