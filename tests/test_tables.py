"""One naming scheme for the indices (``METRIC_COLUMNS``) in Python, CSV, Parquet and
DataFrames: the flat metrics view, batched runs in one line, and the sweep table exports."""

import math
import sys

import jax
import numpy as np
import pandas as pd
import polars as pl
import pyarrow as pa
import pytest

import quadjax as qj
from quadjax.core._metrics import FAIL_REASONS, metrics_row, metrics_table
from quadjax.studies._table import SweepResult

COLUMNS = list(qj.studies.METRIC_COLUMNS) + ["status"]


def _cfg(duration=0.3):
    return qj.apply_overrides(qj.paper(), {"sim.duration": duration})


def _expected(m, i=None):
    """The flat names, built field by field from the Metrics record (independent of the view)."""
    g = (
        (lambda x: np.asarray(x, dtype=np.float64).reshape(-1, *np.shape(x)[np.ndim(m.ok) :])[i])
        if i is not None
        else np.asarray
    )
    out = {}
    for field, names in (("l2_e", "l2_e_{}"), ("l2_ec", "l2_ec_{}"), ("l2_u", "l2_u_{}")):
        for k, a in enumerate(("roll", "pitch", "yaw")):
            out[names.format(a)] = float(g(getattr(m, field))[k])
    for k, a in enumerate("xyz"):
        out[f"pos_rms_{a}"] = float(g(m.pos_rms)[k])
    for field in ("t_conv", "converged"):
        for k, a in enumerate("xy"):
            out[f"{field}_{a}"] = float(g(getattr(m, field))[k])
    out.update(
        pos_rms_total=float(g(m.pos_rms_total)),
        max_angle_deg=float(g(m.max_angle)),
        saturated_fraction=float(g(m.saturated_fraction)),
        pos_err_max=float(g(m.pos_err_max)),
        pos_err_mean=float(g(m.pos_err_mean)),
        success=float(g(m.success)),
        heading_rms=float(g(m.heading_rms)),
        effort=float(g(m.effort)),
        fail_time=float(g(m.fail_time)),
        fail_reason=FAIL_REASONS[int(g(m.fail_reason))],
        status="ok" if bool(g(m.ok)) else "diverged",
    )
    return out


def test_one_run_flat_dict_has_the_csv_names_and_values():
    m = qj.simulate(_cfg()).metrics
    d = m.to_dict()
    assert list(d) == COLUMNS
    assert d == _expected(m) and metrics_row(m) == d
    assert {k: v.tolist() for k, v in metrics_table(m).items()} == {k: [v] for k, v in d.items()}  # one row
    assert d["status"] == "ok" and d["fail_reason"] == "none" and math.isinf(d["fail_time"])
    assert all(type(v) is float for k, v in d.items() if k not in ("fail_reason", "status"))
    assert COLUMNS.index("fail_reason") == COLUMNS.index("fail_time") + 1


def test_batched_metrics_are_one_dataframe_and_match_single_runs():
    cfg = _cfg(3.0)
    alphas = np.array([[0.005, 50.0, 0.01], [0.02, 0.004, 0.008]])  # α = 50 diverges
    hosm = cfg.with_mechanism("mit_hosm")
    run = jax.jit(jax.vmap(jax.vmap(lambda a: qj.simulate(hosm.set("mechanism.alpha_p", a), log=False).metrics)))
    m = run(alphas)
    df = pd.DataFrame(metrics_table(m))
    assert list(df.columns) == COLUMNS and len(df) == 6
    for i in range(6):
        assert df.iloc[i].to_dict() == _expected(m, i)
    assert list(df["status"]) == ["ok", "diverged", "ok", "ok", "ok", "ok"]
    assert df["fail_reason"][1] in FAIL_REASONS[1:] and df["fail_time"][1] < 3.0
    # member 4 (row 1, column 1) alone gives the same numbers (C order of the flattened axes)
    alone = qj.simulate(hosm.set("mechanism.alpha_p", 0.004), log=False).metrics.to_dict()
    np.testing.assert_allclose(
        [df.iloc[4][c] for c in qj.studies.METRIC_COLUMNS if c != "fail_reason"],
        [alone[c] for c in qj.studies.METRIC_COLUMNS if c != "fail_reason"],
        rtol=1e-6,
    )


def test_metrics_dict_uses_the_same_names():
    m = qj.simulate(_cfg()).metrics
    flat, nested = m.to_dict(), qj.studies.metrics_dict(m)
    for group, keys in (
        ("l2_e", ("roll", "pitch", "yaw")),
        ("l2_ec", ("roll", "pitch", "yaw")),
        ("l2_u", ("roll", "pitch", "yaw")),
        ("pos_rms", ("x", "y", "z")),
    ):
        assert nested[group] == {k: flat[f"{group}_{k}"] for k in keys}
    for k in ("pos_rms_total", "max_angle_deg", "saturated_fraction", "fail_time", "fail_reason", "status"):
        assert nested[k] == flat[k]
    assert nested["ok"] is True


def test_metrics_fields_name_their_units():
    m = qj.simulate(_cfg()).metrics
    assert m.fields, "a run has index fields"
    for f in m.fields:
        assert f.unit and f.label and f.better in ("min", "max"), f
    assert m.columns == tuple(m.to_dict())[:-1]  # the flat view's names, status aside


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "s"
    spec = qj.SweepSpec((qj.SweepParam("mechanism.alpha_p", values=(0.005, 50.0, 0.01)),), mechanisms=("mit_hosm",))
    return qj.sweep(_cfg(3.0), spec, out, chunk=3, progress=False), out


def test_sweep_csv_parquet_and_dataframes_agree(swept):
    res, out = swept
    assert res.columns[-3:] == ["fail_time", "fail_reason", "status"]
    assert res.columns == ["mechanism", "member", "mechanism.alpha_p", *COLUMNS]
    csv = pd.read_csv(out / "results.csv")
    parquet = pd.read_parquet(out / "results.parquet")
    frames = [res.to_pandas(), csv, parquet, res.to_polars().to_pandas(), res.to_arrow().to_pandas()]
    for df in frames:
        assert list(df.columns) == res.columns
        assert list(df["status"]) == ["ok", "diverged", "ok"]
        assert list(df["fail_reason"]) == [str(x) for x in res.column("fail_reason")]
        for c in ("mechanism.alpha_p", *qj.studies.METRIC_COLUMNS[:-1]):
            np.testing.assert_array_equal(df[c].to_numpy(dtype=float), res.column(c).astype(float), err_msg=c)
    assert res.column("fail_reason")[1] in FAIL_REASONS[1:] and list(res.column("fail_reason")[[0, 2]]) == [
        "none",
        "none",
    ]
    assert res.to_arrow().schema.field("member").type == pa.int64()
    assert res.to_polars().schema["fail_reason"] == pl.String
    # the sweep's rows are the single runs' flat dicts
    one = qj.simulate(_cfg(3.0).with_mechanism("mit_hosm").set("mechanism.alpha_p", 0.01), log=False).metrics.to_dict()
    row = dict(zip(res.columns, res.rows[2]))
    assert row["fail_reason"] == one["fail_reason"] and row["status"] == one["status"]
    np.testing.assert_allclose(row["l2_e_pitch"], one["l2_e_pitch"], rtol=1e-5)


def test_to_parquet_round_trip(swept, tmp_path):
    res, _ = swept
    p = res.to_parquet(tmp_path / "t.parquet")
    back = pl.read_parquet(p)
    assert back.columns == res.columns and back["fail_time"].to_list()[0] == math.inf


@pytest.mark.parametrize(
    "method, module",
    [("to_pandas", "pandas"), ("to_polars", "polars"), ("to_arrow", "pyarrow"), ("parquet_bytes", "pyarrow")],
)
def test_missing_library_names_the_tables_extra(method, module, monkeypatch):
    res = SweepResult(["mechanism", "member", "l2_e_pitch"], [["mit", 0, 1.5]])
    monkeypatch.setitem(sys.modules, module, None)  # import now raises ImportError
    monkeypatch.setitem(sys.modules, module + ".parquet", None)
    with pytest.raises(ImportError, match=r"quadjax\[tables\]") as err:
        getattr(res, method)()
    assert module in str(err.value)


def test_sweep_result_still_importable_from_sweep_module():
    from quadjax.studies._sweep import SweepResult as Old

    assert Old is SweepResult is qj.studies.SweepResult


def test_a_1000_member_vmapped_run_is_one_dataframe_in_one_line():
    """The notebook pattern: 1000 gain sets in one vmapped run, then one line to a DataFrame."""
    cfg = qj.paper("mit_hosm").set("sim.duration", 0.2)
    gammas = np.geomspace(1e4, 1e6, 1000)
    m = jax.jit(jax.vmap(lambda g: qj.simulate(cfg.set("adapt.gamma_p", g), log=False).metrics))(gammas)
    df = pd.DataFrame(qj.metrics_table(m))
    assert df.shape == (1000, len(COLUMNS)) and list(df.columns) == COLUMNS
    one = qj.metrics_table(qj.simulate(cfg.set("adapt.gamma_p", gammas[417]), log=False).metrics)
    assert df.loc[417, "status"] == one["status"][0]
    np.testing.assert_allclose(df.loc[417, "l2_e_pitch"], one["l2_e_pitch"][0], rtol=1e-6)
