"""Progress bars for sweeps, robustness studies and tuning (``tqdm.auto``: a widget in
notebooks, a text bar on stderr elsewhere).

The rate and the time left exclude compilation: an update that includes a compile
(``compiled=True``: the first chunk of each compiled program, the first tuning step) and
units reused from disk (``computed=False``, on ``--resume``) count towards the bar but
not towards the rate.  Until a compile-free update has been timed the bar says so instead
of printing a rate.  ``enabled=False`` prints nothing at all.
"""

from __future__ import annotations

import math
import time

__all__ = ["Progress"]


class Progress:
    """A bar over ``total`` units (members, steps), with a rate in ``per_unit`` inner
    units (e.g. member-steps: ``per_unit`` = steps per member) and an ETA.

    Args:
      total: units to do (including those already done on disk).
      desc: the bar's label.
      unit: the name of a unit (``"members"``, ``"steps"``).
      per_unit, rate_unit: the rate is shown as ``units/s × per_unit`` in ``rate_unit``
        (``1e6`` scaling with ``"M member-steps/s"``: ``rate_scale``).
      enabled: ``False`` silences everything.
      file: where the text bar goes (default: stderr at construction).
    """

    def __init__(
        self,
        total: int,
        *,
        desc: str = "",
        unit: str = "members",
        per_unit: float = 1.0,
        rate_unit: str = "members/s",
        rate_scale: float = 1.0,
        enabled: bool = True,
        file=None,
    ):
        self.total, self.unit, self.per_unit = int(total), unit, float(per_unit)
        self.rate_unit, self.rate_scale, self.enabled = rate_unit, float(rate_scale), bool(enabled)
        self.done = self.reused = self.timed_units = 0
        self.timed_s = 0.0
        self.info = ""
        self.last = time.perf_counter()
        self.bar = None
        if self.enabled:
            from tqdm.auto import tqdm

            self.bar = tqdm(
                total=self.total,
                desc=desc,
                unit=f" {unit}",
                file=file,
                leave=True,
                dynamic_ncols=True,
                mininterval=0.0,
                bar_format="{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt}{unit}{postfix}",
            )

    def note(self, text: str) -> None:
        """One line above the bar (``"resuming: 3 of 8 chunks done"``)."""
        if self.bar is not None:
            self.bar.write(text, file=self.bar.fp)

    @property
    def rate(self) -> float | None:
        """Units per second over the compile-free computed updates (``None``: none yet)."""
        return self.timed_units / self.timed_s if self.timed_units and self.timed_s > 0 else None

    @property
    def eta(self) -> float | None:
        """Seconds left at ``rate`` (0 when everything is done; ``None``: not known yet)."""
        left = self.total - self.done
        if left <= 0:
            return 0.0
        r = self.rate
        return left / r if r else None

    def status(self) -> str:
        """The text after the bar: the rate and time left, or why there is none yet."""
        parts = [self.info] if self.info else []
        if self.done >= self.total:
            parts.append("done")
        elif self.rate is None and self.timed_units == 0 and self.reused == self.done:
            parts.append(f"{self.reused} {self.unit} from disk")
        elif self.rate is None:
            parts.append("rate: measured after the first (compiling) call")
        else:
            rate = self.rate * self.per_unit / self.rate_scale
            parts.append(f"{rate:.3g} {self.rate_unit}, left {_duration(self.eta)}")
        return ", ".join(parts)

    def update(
        self, n: int, *, computed: bool = True, compiled: bool = False, desc: str | None = None, info: str | None = None
    ) -> None:
        """``n`` more units done: ``computed=False`` for units reused from disk,
        ``compiled=True`` for an update whose time includes compiling."""
        now = time.perf_counter()
        dt, self.last = now - self.last, now
        self.done += n
        if not computed:
            self.reused += n
        elif not compiled:
            self.timed_units += n
            self.timed_s += dt
        if info is not None:
            self.info = info
        if self.bar is not None:
            if desc is not None:
                self.bar.set_description_str(desc, refresh=False)
            self.bar.set_postfix_str(self.status(), refresh=False)
            self.bar.update(n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.set_postfix_str(self.status(), refresh=False)
            self.bar.close()
            self.bar = None


def _duration(s: float | None) -> str:
    if s is None or not math.isfinite(s):
        return "?"
    if s < 60:
        return f"{s:.0f} s"
    if s < 3600:
        return f"{s // 60:.0f} min {s % 60:02.0f} s"
    return f"{s // 3600:.0f} h {s % 3600 // 60:02.0f} min"
