"""The provenance record every output carries: what computed it, where and in which
precision.

``provenance(dtype)`` is one flat dict of strings and integers (so it fits TOML, where a
config file holds it as its ``[provenance]`` table, and strict JSON alike)::

    quadjax, jax, jaxlib, numpy, python   versions
    precision                             float dtype of the run ("float32" | "float64")
    platform, devices, device_kind        the JAX backend, its device count and kind
    processes                             jax.process_count()
    created                               UTC time the record was made (ISO 8601)

It describes a run; it never changes one: config loaders ignore ``[provenance]``.
"""

from __future__ import annotations

import platform
import time

import numpy as np

__all__ = ["provenance"]


def provenance(dtype=None) -> dict:
    """The record for a run in ``dtype`` (default: the current default float dtype)."""
    import jax
    import jaxlib

    from .._version import __version__
    from ..core._simulate import float_dtype

    devs = jax.devices()
    return dict(
        quadjax=__version__,
        jax=jax.__version__,
        jaxlib=jaxlib.__version__,
        numpy=np.__version__,
        python=platform.python_version(),
        precision=np.dtype(dtype or float_dtype()).name,
        platform=devs[0].platform,
        devices=len(devs),
        device_kind=str(devs[0].device_kind),
        processes=int(jax.process_count()),
        created=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    )
