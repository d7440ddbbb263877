"""Comparison of measured beds: differences, combined uncertainties, pass/fail.

For a reference bed ``A`` and every other bed ``B``, and every metric present in both::

    diff = B - A,   se = sqrt(se_A² + se_B²),   z = diff / se,

and, for metrics with a stated tolerance, ``passed = |diff| <= abs + rel·|A| + sigma·se``
(a :class:`Tolerance`; a plain float is an absolute tolerance). A ``default`` tolerance (e.g.
``Tolerance(sigma=3)``: within three combined standard errors) judges the metrics without a
tolerance of their own whose errors are known on both sides. Metrics not judged are reported
with ``passed = None``. Unknown errors count as 0 in ``se`` and are flagged. A comparison in
which no metric was judged has not passed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .measure import Measurement

__all__ = ["Tolerance", "MetricComparison", "Comparison", "compare"]


@dataclass(frozen=True)
class Tolerance:
    """Allowed ``|diff| <= abs + rel·|reference| + sigma·se``.

    Parameters
    ----------
    abs : float
        Absolute tolerance (units of the metric), >= 0.
    rel : float
        Relative tolerance, >= 0.
    sigma : float
        Allowance in combined standard errors, >= 0 (default 0: the tolerance alone decides).
    """

    abs: float = 0.0
    rel: float = 0.0
    sigma: float = 0.0

    def __post_init__(self):
        for name in ("abs", "rel", "sigma"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"Tolerance.{name} must be a finite number >= 0, got {v!r}")

    @classmethod
    def coerce(cls, t):
        if isinstance(t, Tolerance):
            return t
        if isinstance(t, dict):
            return cls(**t)
        if isinstance(t, (int, float)):
            return cls(abs=float(t))
        raise ValueError(f"a tolerance must be a number, a dict or a Tolerance, got {t!r}")

    def allowed(self, reference, se):
        return self.abs + self.rel * abs(reference) + self.sigma * (se if math.isfinite(se) else 0)

    def describe(self):
        parts = []
        if self.abs:
            parts.append(f"{self.abs:g}")
        if self.rel:
            parts.append(f"{self.rel:g}·|ref|")
        if self.sigma:
            parts.append(f"{self.sigma:g}σ")
        return " + ".join(parts) or "0"


@dataclass(frozen=True)
class MetricComparison:
    """One metric of one bed against the reference."""

    metric: str
    reference: str
    other: str
    value_ref: float
    value_other: float
    err_ref: float
    err_other: float
    diff: float
    se: float
    z: float
    tolerance: Tolerance | None
    allowed: float | None
    passed: bool | None
    errors_known: bool

    def to_dict(self):
        d = {k: getattr(self, k) for k in ("metric", "reference", "other", "value_ref",
                                           "value_other", "err_ref", "err_other", "diff", "se",
                                           "z", "allowed", "passed", "errors_known")}
        d = {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
             for k, v in d.items()}
        d["tolerance"] = None if self.tolerance is None else vars(self.tolerance)
        return d


class Comparison:
    """Result of :func:`compare`: rows of :class:`MetricComparison`."""

    def __init__(self, rows, reference, names):
        self.rows = list(rows)
        self.reference = reference
        self.names = list(names)

    @property
    def judged(self):
        """The rows with a verdict."""
        return [r for r in self.rows if r.passed is not None]

    @property
    def passed(self):
        """True when at least one metric was judged and every judged metric passed."""
        return bool(self.judged) and all(r.passed for r in self.judged)

    def verdict(self):
        """One line: the result, what was judged and what was not."""
        judged = sorted({r.metric for r in self.judged})
        not_judged = sorted({r.metric for r in self.rows} - set(judged))
        tail = f"; not judged (no tolerance, or no error estimate): {', '.join(not_judged)}" if not_judged else ""
        if not judged:
            return f"FAIL: no metric was judged{tail}"
        head = "PASS" if self.passed else f"FAIL ({len(self.failures)} of {len(self.judged)} comparisons)"
        return f"{head}; judged: {', '.join(judged)}{tail}"

    @property
    def failures(self):
        return [r for r in self.rows if r.passed is False]

    def get(self, metric, other=None):
        """The row of ``metric`` (for bed ``other``, default the only other bed)."""
        rows = [r for r in self.rows if r.metric == metric and (other is None or r.other == other)]
        if len(rows) != 1:
            raise KeyError(f"{len(rows)} rows for metric {metric!r}, other {other!r}")
        return rows[0]

    def to_dict(self):
        return {"reference": self.reference, "beds": self.names, "passed": self.passed,
                "verdict": self.verdict(), "rows": [r.to_dict() for r in self.rows]}

    def _table(self):
        head = ["metric", self.reference, "other", "value", "diff", "± se", "z", "tol", "result"]
        out = []
        for r in self.rows:
            out.append([r.metric, _fmt(r.value_ref, r.err_ref), r.other,
                        _fmt(r.value_other, r.err_other), f"{r.diff:+.4g}",
                        f"{r.se:.2g}" + ("" if r.errors_known else "?"),
                        "" if not math.isfinite(r.z) else f"{r.z:+.2f}",
                        "" if r.tolerance is None else r.tolerance.describe(),
                        {True: "pass", False: "FAIL", None: "-"}[r.passed]])
        return head, out

    def to_text(self):
        """Plain-text table."""
        head, rows = self._table()
        w = [max(len(str(x)) for x in col) for col in zip(head, *rows)]
        line = lambda row: "  ".join(str(x).ljust(n) for x, n in zip(row, w))  # noqa: E731
        return "\n".join([line(head), line(["-" * n for n in w])] + [line(r) for r in rows]
                         + [f"overall: {self.verdict()}"])

    def to_markdown(self):
        """Markdown table."""
        head, rows = self._table()
        out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        out += ["| " + " | ".join(str(x) for x in r) + " |" for r in rows]
        out.append("")
        out.append(f"**overall: {'pass' if self.passed else 'FAIL'}** ({self.verdict()})")
        return "\n".join(out)

    __str__ = to_text


def _fmt(v, e):
    if not math.isfinite(v):
        return "nan"
    if math.isfinite(e) and e > 0:
        return f"{v:.5g} ± {e:.2g}"
    return f"{v:.5g}"


def compare(measurements, tolerances=None, reference=None, metrics=None, default=None):
    """Compare two or more measured beds.

    Parameters
    ----------
    measurements : dict[str, Measurement or dict]
        Name → measurement (dicts are read with :meth:`Measurement.from_dict`).
    tolerances : dict[str, float or dict or Tolerance], optional
        Metric → tolerance; metrics not listed get no verdict.
    reference : str, optional
        Name of the reference bed (default: the first).
    metrics : list of str, optional
        Metrics to compare (default: every metric present in the reference and the other bed).
    default : float or dict or Tolerance, optional
        Tolerance of every metric not in ``tolerances`` whose standard errors are known in both
        beds (e.g. ``Tolerance(sigma=3)``); default none.

    Returns
    -------
    Comparison
    """
    if not isinstance(measurements, dict) or len(measurements) < 2:
        raise ValueError("compare needs a dict of at least two measurements")
    ms = {k: (v if isinstance(v, Measurement) else Measurement.from_dict(v))
          for k, v in measurements.items()}
    names = list(ms)
    ref = names[0] if reference is None else reference
    if ref not in ms:
        raise ValueError(f"reference {ref!r} is not one of {names}")
    tols = {k: Tolerance.coerce(t) for k, t in (tolerances or {}).items()}
    default = None if default is None else Tolerance.coerce(default)
    A = ms[ref]
    rows = []
    for other in names:
        if other == ref:
            continue
        B = ms[other]
        keys = metrics if metrics is not None else [k for k in A.values if k in B.values]
        for k in keys:
            if k not in A.values or k not in B.values:
                raise ValueError(f"metric {k!r} missing in {ref!r} or {other!r}")
            a, b = float(A.values[k]), float(B.values[k])
            ea, eb = A.error(k), B.error(k)
            known = math.isfinite(ea) and math.isfinite(eb)
            se = math.sqrt((ea if math.isfinite(ea) else 0.0) ** 2
                           + (eb if math.isfinite(eb) else 0.0) ** 2)
            diff = b - a
            z = diff / se if se > 0 else (0.0 if diff == 0 else math.copysign(math.inf, diff))
            t = tols.get(k)
            if t is None and known:
                t = default
            allowed = passed = None
            if t is not None:
                allowed = t.allowed(a, se)
                passed = bool(math.isfinite(diff) and abs(diff) <= allowed)
            rows.append(MetricComparison(k, ref, other, a, b, ea, eb, diff, se, z, t, allowed,
                                         passed, known))
    if not rows:
        raise ValueError(f"no metric to compare: the beds {names} have no metric in common")
    unknown = set(tols) - {r.metric for r in rows}
    if unknown:
        raise ValueError(f"tolerances given for metrics not measured: {sorted(unknown)}")
    return Comparison(rows, ref, names)
