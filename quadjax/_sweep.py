"""Sweeps over thousands of settings: designs, chunked ``jit(vmap(...))`` execution sharded
over local devices (and over processes with ``jax.distributed``), atomic per-chunk
results on disk, ``--resume``, and a CSV table.

The numbers of one member never depend on the others: members are independent lanes of
a ``vmap``, every chunk has the same static shape (the last one is padded), and a member
that diverges is frozen and flagged (``status = diverged``, ``fail_time``).
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import io
import json
import math
import os
import platform
import re
import sys
import time
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ._config import SECTIONS, Config
from ._io import ConfigError, apply_overrides, config_to_dict, load_config
from ._params import MECHANISMS, num_steps

__all__ = ["SweepParam", "SweepSpec", "sweep", "design_points", "load_sweep_spec", "SweepResult", "DESIGNS"]

DESIGNS = ("grid", "uniform", "loguniform", "lhs")
_THROTTLE = float(os.environ.get("QUADJAX_SWEEP_THROTTLE", "0") or 0)
_KEY = re.compile(r"^([a-z0-9_]+)\.([a-z0-9_]+)(?:\[(\d)\])?$")


@dataclasses.dataclass(frozen=True)
class SweepParam:
    """One swept key.

    ``key`` is a dotted config path to a numeric leaf, optionally with an axis index
    (``reference.omega_n[1]`` sweeps pitch only; without an index a per-axis field is set
    on all axes).  Give either ``values`` (explicit grid) or ``low``/``high`` with
    ``scale`` (``linear`` or ``log``) and, for grids, ``num`` points.
    """

    key: str
    low: float | None = None
    high: float | None = None
    scale: str = "linear"
    num: int | None = None
    values: tuple[float, ...] | None = None


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    """What to sweep: a design over ``params`` for each of ``mechanisms``."""

    params: tuple[SweepParam, ...]
    design: str = "grid"
    samples: int = 0
    seed: int = 0
    mechanisms: tuple[str, ...] = ("mit_hosm",)

    def to_dict(self) -> dict:
        return dict(
            design=self.design,
            samples=self.samples,
            seed=self.seed,
            mechanisms=list(self.mechanisms),
            params=[{k: v for k, v in dataclasses.asdict(p).items() if v is not None} for p in self.params],
        )


def _err(key, value, allowed):
    return ConfigError(key, value, allowed)


def _field_meta(cfg: Config, key: str):
    m = _KEY.match(key)
    if not m:
        raise _err(key, None, "swept keys look like section.field or section.field[i]")
    sec, name, idx = m.group(1), m.group(2), m.group(3)
    if sec not in SECTIONS:
        raise _err(key, None, "unknown section; valid sections: " + ", ".join(SECTIONS))
    obj = getattr(cfg, sec)
    if obj is None and sec == "plant":  # plant.* keys start from the nominal vehicle
        obj = cfg.quad
    fields = {f.name: f for f in dataclasses.fields(obj)}
    leaves = [n for n, f in fields.items() if f.metadata.get("kind") in ("leaf", "key") and len(f.metadata.get("shape", ())) <= 1]
    if name not in leaves:
        raise _err(key, None, f"not a numeric leaf; sweepable keys in [{sec}]: " + ", ".join(f"{sec}.{n}" for n in leaves))
    meta = fields[name].metadata
    shape = meta.get("shape", ())
    if meta.get("kind") == "key":
        shape = ()  # a swept key is given as an integer stream index
    if idx is not None and (len(shape) != 1 or int(idx) >= shape[0]):
        raise _err(key, None, f"{sec}.{name} has no axis index {idx}")
    return meta


def validate_spec(cfg: Config, spec: SweepSpec) -> None:
    """Reject bad specs before anything is compiled."""
    if spec.design not in DESIGNS:
        raise _err("design", spec.design, "must be one of " + ", ".join(map(repr, DESIGNS)))
    if not spec.params:
        raise _err("params", [], "a sweep needs at least one swept key")
    for m in spec.mechanisms:
        if m not in MECHANISMS:
            raise _err("mechanisms", m, "must be a list of " + ", ".join(map(repr, MECHANISMS)))
    if not spec.mechanisms:
        raise _err("mechanisms", [], "must name at least one of " + ", ".join(map(repr, MECHANISMS)))
    if not isinstance(spec.samples, int) or spec.samples < 0:
        raise _err("samples", spec.samples, "must be an integer >= 0")
    if spec.design != "grid" and spec.samples < 1:
        raise _err("samples", spec.samples, f"design {spec.design!r} needs samples >= 1")
    seen = set()
    for p in spec.params:
        meta = _field_meta(cfg, p.key)
        if p.key in seen:
            raise _err(f"params.{p.key}", None, "is swept twice")
        seen.add(p.key)
        k = f"params.{p.key}"
        if p.scale not in ("linear", "log"):
            raise _err(f"{k}.scale", p.scale, "must be 'linear' or 'log'")
        if p.values is not None:
            vals = np.asarray(p.values, dtype=float)
            if vals.size == 0:
                raise _err(f"{k}.values", list(p.values), "is empty")
            if spec.design != "grid":
                raise _err(f"{k}.values", list(p.values), "explicit values need design = 'grid'")
        else:
            if p.low is None or p.high is None:
                raise _err(k, None, "needs low and high (or values)")
            vals = np.asarray([p.low, p.high], dtype=float)
            if not np.all(np.isfinite(vals)):
                raise _err(f"{k}.low", p.low, "low and high must be finite")
            if not p.high > p.low:
                raise _err(f"{k}.high", p.high, f"empty range: high must be > low = {p.low}")
            scale = "log" if spec.design == "loguniform" else p.scale
            if scale == "log" and not p.low > 0:
                raise _err(f"{k}.low", p.low, "log scale needs low > 0")
            if spec.design == "grid" and (not isinstance(p.num, int) or p.num < 1):
                raise _err(f"{k}.num", p.num, "grid design needs num >= 1 points")
        check = meta.get("check")
        if check == "positive" and not np.all(vals > 0):
            raise _err(k, vals.tolist(), f"{p.key} must be > 0: the range must stay positive")
        if check == "nonneg" and not np.all(vals >= 0):
            raise _err(k, vals.tolist(), f"{p.key} must be >= 0: the range must stay non-negative")


def design_points(spec: SweepSpec) -> np.ndarray:
    """The (members, params) table of swept values in float64, seeded and reproducible."""
    P = len(spec.params)
    rng = np.random.default_rng(spec.seed)

    def scale_of(p):
        return "log" if spec.design == "loguniform" else p.scale

    def from_unit(p, u):
        if scale_of(p) == "log":
            return np.exp(np.log(p.low) + u * (np.log(p.high) - np.log(p.low)))
        return p.low + u * (p.high - p.low)

    if spec.design == "grid":
        axes = []
        for p in spec.params:
            if p.values is not None:
                axes.append(np.asarray(p.values, dtype=float))
            elif p.num == 1:
                axes.append(np.asarray([p.low], dtype=float))
            elif scale_of(p) == "log":
                axes.append(np.geomspace(p.low, p.high, p.num))
            else:
                axes.append(np.linspace(p.low, p.high, p.num))
        mesh = np.meshgrid(*axes, indexing="ij")
        return np.stack([m.ravel() for m in mesh], axis=1)
    n = spec.samples
    if spec.design in ("uniform", "loguniform"):
        u = rng.random((n, P))
    else:  # Latin hypercube: one sample per stratum per dimension
        u = (np.stack([rng.permutation(n) for _ in range(P)], axis=1) + rng.random((n, P))) / n
    return np.stack([from_unit(p, u[:, j]) for j, p in enumerate(spec.params)], axis=1)


def with_plant(cfg: Config, keys: Sequence[str]) -> Config:
    """Give ``cfg`` an explicit plant (a copy of the nominal vehicle) if ``plant.*`` is swept."""
    if cfg.plant is None and any(k.startswith("plant.") for k in keys):
        return dataclasses.replace(cfg, plant=cfg.quad)
    return cfg


def _apply(cfg: Config, keys: Sequence[str], row):
    import jax
    import jax.numpy as jnp

    cfg = with_plant(cfg, keys)
    for j, key in enumerate(keys):
        m = _KEY.match(key)
        base = f"{m.group(1)}.{m.group(2)}"
        obj = getattr(cfg, m.group(1))
        meta = {f.name: f for f in dataclasses.fields(obj)}[m.group(2)].metadata
        if meta.get("kind") == "key":
            # a swept PRNG key: the value is a stream index folded into the base key
            base_key = jax.random.wrap_key_data(jnp.asarray(cfg.get(base), dtype=jnp.uint32))
            new = jax.random.key_data(jax.random.fold_in(base_key, row[j].astype(jnp.uint32)))
            cfg = cfg.set(base, new)
        elif m.group(3) is None:
            cfg = cfg.set(base, row[j])
        else:
            cur = jnp.asarray(cfg.get(base), dtype=row.dtype)
            cfg = cfg.set(base, cur.at[int(m.group(3))].set(row[j]))
    return cfg


# ------------------------------------------------------------------------- columns

_AX = ("roll", "pitch", "yaw")
METRIC_COLUMNS = (
    [f"l2_e_{a}" for a in _AX]
    + [f"l2_ec_{a}" for a in _AX]
    + [f"l2_u_{a}" for a in _AX]
    + ["pos_rms_x", "pos_rms_y", "pos_rms_z", "pos_rms_total", "max_angle_deg", "saturated_fraction", "fail_time"]
)


def _metrics_matrix(m) -> np.ndarray:
    cols = [m.l2_e, m.l2_ec, m.l2_u, m.pos_rms]
    out = [np.asarray(c, dtype=np.float64) for c in cols]
    rest = [np.asarray(x, dtype=np.float64)[:, None] for x in (m.pos_rms_total, m.max_angle, m.saturated_fraction, m.fail_time)]
    return np.concatenate(out + rest, axis=1)


@dataclasses.dataclass
class SweepResult:
    """The sweep table: one row per (mechanism, member)."""

    columns: list[str]
    rows: list[list[Any]]
    path: Path | None = None

    def column(self, name: str) -> np.ndarray:
        i = self.columns.index(name)
        return np.asarray([r[i] for r in self.rows])

    def to_csv(self) -> str:
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(self.columns)
        for r in self.rows:
            w.writerow([repr(float(x)) if isinstance(x, (float, np.floating)) else x for x in r])
        return buf.getvalue()


# ----------------------------------------------------------------------- execution


def _devices():
    import jax

    return jax.local_devices()


def _bytes_per_member(cfg: Config, dtype) -> int:
    # Carry and per-step temporaries of one member (a few hundred floats), with slack
    # for XLA's buffers; the scan stores no trajectory.
    itemsize = np.dtype(dtype).itemsize
    return 4096 * itemsize


def choose_chunk(members: int, cfg: Config, dtype, memory_budget: float = 512e6, max_chunk: int = 4096) -> int:
    """Chunk size: as many members as fit ``memory_budget``, a multiple of the devices."""
    ndev = len(_devices())
    fit = int(memory_budget // _bytes_per_member(cfg, dtype))
    chunk = max(1, min(members, fit, max_chunk))
    return max(ndev, (chunk + ndev - 1) // ndev * ndev)


def _compile_runner(cfg: Config, keys, chunk: int, dtype):
    import jax
    import jax.numpy as jnp
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    from ._simulate import simulate

    def one(row):
        return simulate(_apply(cfg, keys, row), log=False, dtype=dtype).metrics

    devs = _devices()
    fn = jax.jit(jax.vmap(one))
    if len(devs) > 1 and chunk % len(devs) == 0 and jax.process_count() == 1:
        mesh = Mesh(np.asarray(devs), ("batch",))
        sharding = NamedSharding(mesh, PartitionSpec("batch"))
        return lambda x: fn(jax.device_put(jnp.asarray(x, dtype=dtype), sharding))
    return lambda x: fn(jnp.asarray(x, dtype=dtype))


class _Progress:
    def __init__(self, total: int, steps: int, enabled: bool, stream=None):
        self.total, self.steps, self.enabled = total, steps, enabled
        self.stream = stream or sys.stderr
        self.done = 0
        self.t0 = time.perf_counter()
        self.run_done = 0

    def update(self, n: int, computed: bool = True, label: str = ""):
        self.done += n
        if computed:
            self.run_done += n
        if not self.enabled:
            return
        el = time.perf_counter() - self.t0
        rate = self.run_done * self.steps / el if el > 0 else 0.0
        left = self.total - self.done
        eta = left * self.steps / rate if rate > 0 else float("nan")
        frac = self.done / self.total
        bar = "#" * int(30 * frac) + "-" * (30 - int(30 * frac))
        self.stream.write(
            f"\r[{bar}] {self.done}/{self.total} members  {rate / 1e6:7.2f} M member-steps/s  "
            f"left {eta:6.0f} s {label:<14}"
        )
        self.stream.flush()

    def close(self):
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()


def _versions() -> dict:
    import jax

    import quadjax

    return dict(quadjax=quadjax.__version__, jax=jax.__version__, numpy=np.__version__, python=platform.python_version())


def _manifest(cfg: Config, spec: SweepSpec, chunk: int, dtype, members: int) -> dict:
    return dict(
        kind="quadjax-sweep",
        base_config=config_to_dict(cfg),
        spec=spec.to_dict(),
        seed=spec.seed,
        chunk=chunk,
        dtype=str(np.dtype(dtype)),
        members=members,
        versions=_versions(),
    )


def _same_work(a: dict, b: dict) -> list[str]:
    """Keys of the manifest that differ in a way that changes results."""
    return [k for k in ("base_config", "spec", "chunk", "dtype", "members", "points_sha256") if a.get(k) != b.get(k)]


def _atomic_write(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    tmp.replace(path)


def sweep(
    cfg: Config,
    spec: SweepSpec,
    out: str | Path | None = None,
    *,
    resume: bool = False,
    chunk: int | None = None,
    memory_budget: float = 512e6,
    dtype=None,
    progress: bool = True,
    process_index: int | None = None,
    process_count: int | None = None,
    wait_timeout: float = 7 * 24 * 3600.0,
    points: np.ndarray | None = None,
) -> SweepResult:
    """Run ``spec`` on top of ``cfg``; one compiled program per mechanism.

    Args:
      cfg: the base configuration (validated).
      spec: the design (see ``SweepSpec``).
      out: directory for ``manifest.json``, ``chunks/`` and ``results.csv``; ``None``
        keeps everything in memory.
      resume: continue a killed sweep in ``out`` from its finished chunks.  Refused if
        the spec, base config, chunk or dtype differ.
      chunk: members per compiled call (default from ``memory_budget``, a multiple of
        the local device count).
      dtype: float dtype (default: float64 with x64 enabled, else float32).
      progress: show a progress bar on stderr.
      process_index, process_count: for multi-process runs (default from
        ``jax.process_index()``/``jax.process_count()``); process p computes chunks
        ``p, p + count, ...``; every process returns the whole table once all are done
        (waiting at most ``wait_timeout`` s); process 0 writes it.

    Returns:
      ``SweepResult`` with columns ``mechanism, member, <swept keys>, <metrics>, status``.
    """
    import jax

    from ._simulate import float_dtype

    if points is None:
        validate_spec(cfg, spec)
        points = design_points(spec)
    else:  # a given design (e.g. Monte Carlo samples): check the keys and the shape only
        points = np.asarray(points, dtype=np.float64)
        for p in spec.params:
            _field_meta(cfg, p.key)
        if points.ndim != 2 or points.shape[1] != len(spec.params) or points.shape[0] < 1:
            raise _err("points", points.shape, f"must be (members, {len(spec.params)})")
    cfg = with_plant(cfg, [p.key for p in spec.params])
    dtype = np.dtype(dtype or float_dtype())
    members = points.shape[0]
    chunk = chunk or choose_chunk(members, cfg, dtype, memory_budget)
    if chunk < 1:
        raise _err("chunk", chunk, "must be an integer >= 1")
    ndev = len(_devices())
    if chunk % ndev:
        chunk = (chunk + ndev - 1) // ndev * ndev
    pidx = jax.process_index() if process_index is None else process_index
    pcount = jax.process_count() if process_count is None else process_count
    keys = [p.key for p in spec.params]
    n_chunks = math.ceil(members / chunk)
    if pcount > 1 and out is None:
        raise _err("out", None, "a multi-process sweep needs a shared output directory")
    outp = Path(out) if out is not None else None
    manifest = _manifest(cfg, spec, chunk, dtype, members)
    manifest["points_sha256"] = hashlib.sha256(np.ascontiguousarray(points).tobytes()).hexdigest()
    manifest = json.loads(json.dumps(manifest))  # compare as it will be read back
    mpath = outp / "manifest.json" if outp is not None else None

    def check_existing():
        old = json.loads(mpath.read_text())
        diff = _same_work(old, manifest)
        if diff:
            raise _err("--resume", str(outp), "the existing sweep differs in " + ", ".join(diff) + "; resume needs the identical spec, base config, chunk and dtype")

    if outp is not None and pidx == 0:  # process 0 owns the manifest
        if mpath.exists():
            if not resume:
                raise _err("--out", str(outp), "holds a sweep already: pass --resume to continue it, or choose another directory")
            check_existing()
        else:
            (outp / "chunks").mkdir(parents=True, exist_ok=True)
            _atomic_write(mpath, json.dumps(manifest, indent=2).encode())
    token = 0
    if pcount > 1 and jax.process_count() > 1:
        # also a barrier: process 0 has written (or checked) the manifest
        from jax.experimental import multihost_utils

        seed = np.random.default_rng().integers(1, 2**31 - 1)
        token = int(multihost_utils.broadcast_one_to_all(np.int32(seed)))
    if outp is not None:
        if pidx != 0:
            deadline = time.monotonic() + 600
            while not mpath.exists():
                if time.monotonic() > deadline:
                    raise TimeoutError("sweep: process 0 wrote no manifest")
                time.sleep(0.05)
            check_existing()
        (outp / "chunks").mkdir(parents=True, exist_ok=True)

    steps = num_steps(cfg.sim)
    bar = _Progress(members * len(spec.mechanisms), steps, progress and pidx == 0)
    results: dict[str, list[np.ndarray | None]] = {}
    for mech in spec.mechanisms:
        mcfg = cfg.with_mechanism(mech)
        runner = None
        results[mech] = [None] * n_chunks
        for ci in range(n_chunks):
            lo, hi = ci * chunk, min(members, (ci + 1) * chunk)
            cpath = outp / "chunks" / f"{mech}_{ci:06d}.npy" if outp is not None else None
            if cpath is not None and cpath.exists():
                results[mech][ci] = np.load(cpath)
                bar.update(hi - lo, computed=False, label=mech)
                continue
            if ci % pcount != pidx:
                continue
            if runner is None:
                runner = _compile_runner(mcfg, keys, chunk, dtype)
            block = points[lo:hi]
            if hi - lo < chunk:  # pad to the compiled shape with copies of the first row
                block = np.concatenate([block, np.repeat(block[:1], chunk - (hi - lo), axis=0)])
            mat = _metrics_matrix(runner(block))[: hi - lo]
            if cpath is not None:
                buf = io.BytesIO()
                np.save(buf, mat)
                _atomic_write(cpath, buf.getvalue())
            results[mech][ci] = mat
            bar.update(hi - lo, label=mech)
            if _THROTTLE:  # testing aid: slow chunks down so a kill lands mid-sweep
                time.sleep(_THROTTLE)
    bar.close()

    if pcount > 1:
        # Completion markers in the shared output directory, named by a token all
        # processes agreed on at the start: no long-running collective can time out
        # while a slower process is still computing.
        marker = outp / "chunks" / f".done_{token}_{pidx}"
        _atomic_write(marker, b"")
        deadline = time.monotonic() + wait_timeout
        while not all((outp / "chunks" / f".done_{token}_{i}").exists() for i in range(pcount)):
            if time.monotonic() > deadline:
                raise TimeoutError(f"sweep: other processes did not finish within {wait_timeout} s")
            time.sleep(0.1)
        for mech in spec.mechanisms:
            for ci in range(n_chunks):
                if results[mech][ci] is None:
                    results[mech][ci] = np.load(outp / "chunks" / f"{mech}_{ci:06d}.npy")

    columns = ["mechanism", "member", *keys, *METRIC_COLUMNS, "status"]
    rows = []
    fi = METRIC_COLUMNS.index("fail_time")
    for mech in spec.mechanisms:
        mat = np.concatenate(results[mech], axis=0)
        for i in range(members):
            vals = mat[i]
            status = "ok" if math.isinf(vals[fi]) else "diverged"
            rows.append([mech, i, *points[i].tolist(), *vals.tolist(), status])
    res = SweepResult(columns, rows)
    if outp is not None and pidx == 0:
        path = outp / "results.csv"
        _atomic_write(path, res.to_csv().encode())
        res.path = path
    return res


# ------------------------------------------------------------------------ spec file


def load_sweep_spec(path: str | Path, sets: Sequence[str] = ()) -> tuple[Config, SweepSpec]:
    """Read a sweep spec TOML: the base config, the mechanisms and the swept keys.

    Layout::

        base = "experiment.toml"   # optional config file (relative to this file)
        preset = "paper"           # optional base preset
        mechanisms = ["mit", "mit_hosm"]
        design = "grid"            # grid | uniform | loguniform | lhs
        samples = 0                # members for the random designs
        seed = 0
        [set]                      # fixed overrides of the base config
        "sim.duration" = 10.0
        [params."hosm.alpha_p"]
        low = 1e-4
        high = 1e-1
        scale = "log"
        num = 16                   # grid points
    """
    import tomllib

    p = Path(path)
    if not p.is_file():
        raise _err("SPEC", str(path), "must be an existing TOML file")
    try:
        d = tomllib.loads(p.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise _err("SPEC", str(path), f"is not valid TOML ({exc})") from None
    allowed = {"base", "preset", "mechanisms", "design", "samples", "seed", "set", "params"}
    for k in d:
        if k not in allowed:
            raise _err(k, d[k], "unknown sweep-spec key; valid keys: " + ", ".join(sorted(allowed)))
    base = d.get("base")
    base_path = (p.parent / base) if base else None
    cfg = load_config(base_path, preset=d.get("preset"))
    fixed = d.get("set", {})
    if not isinstance(fixed, Mapping):
        raise _err("set", fixed, "must be a table of key = value overrides")
    from ._io import _flatten, parse_set

    items = _flatten(fixed)
    for s in sets:
        k, v = parse_set(s)
        items[k] = v
    cfg = apply_overrides(cfg, items)
    params_d = d.get("params", {})
    if not isinstance(params_d, Mapping) or not params_d:
        raise _err("params", params_d, 'needs at least one swept key, e.g. [params."hosm.alpha_p"] low = 1e-4, high = 1e-1')
    params = []
    for key, pd in params_d.items():
        if not isinstance(pd, Mapping):
            raise _err(f"params.{key}", pd, "must be a table with low/high/scale/num or values")
        extra = set(pd) - {"low", "high", "scale", "num", "values"}
        if extra:
            raise _err(f"params.{key}.{sorted(extra)[0]}", pd[sorted(extra)[0]], "unknown; valid: low, high, scale, num, values")
        for num_key in ("low", "high"):
            if num_key in pd and not (isinstance(pd[num_key], (int, float)) and not isinstance(pd[num_key], bool)):
                raise _err(f"params.{key}.{num_key}", pd[num_key], "must be a number")
        num = pd.get("num")
        if num is not None and (not isinstance(num, int) or isinstance(num, bool)):
            raise _err(f"params.{key}.num", num, "must be an integer >= 1")
        vals = pd.get("values")
        if vals is not None:
            if not isinstance(vals, list) or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
                raise _err(f"params.{key}.values", vals, "must be a list of numbers")
            vals = tuple(float(v) for v in vals)
        params.append(
            SweepParam(
                key=key,
                low=None if "low" not in pd else float(pd["low"]),
                high=None if "high" not in pd else float(pd["high"]),
                scale=pd.get("scale", "linear"),
                num=num,
                values=vals,
            )
        )
    mechs = d.get("mechanisms", ["mit_hosm"])
    if isinstance(mechs, str):
        mechs = [mechs]
    samples = d.get("samples", 0)
    seed = d.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool):
        raise _err("seed", seed, "must be an integer")
    spec = SweepSpec(tuple(params), design=d.get("design", "grid"), samples=samples, seed=seed, mechanisms=tuple(mechs))
    validate_spec(cfg, spec)
    return cfg, spec
