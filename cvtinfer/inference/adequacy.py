"""Can the library reproduce this tissue at all? A joint test and a posterior predictive check.

Two questions decide whether an answer can be backed:

1. **Is the image among the library's tissues?** Per-feature ranges miss joint mismatches (every
   observable in range, their combination never seen: the area spread of a real tissue with the
   shape statistics of a homogeneous one). The test whitens the features with the library's own
   covariance (so that correlated observables count once and rare *combinations* stand out), and
   measures the mean distance to the ``k`` nearest library tissues. The threshold is the 99th
   percentile of the same distance for library tissues whose own images are left out, so about
   1 % of in-model tissues are flagged.
2. **Do the library tissues at the inferred parameters look like the image?** (a posterior
   predictive check). The library rows whose parameters lie inside the inferred intervals (at
   least ``K_MIN`` nearest) give, per observable, a predictive median and spread; each of the
   image's observables gets a z-score. A tissue fails when an observable lies further out than
   ``z_crit``, calibrated like the distance: for held-out library tissues at their out-of-fold
   inferences only ~2 % fail.
3. **Is every checked observable inside the library's envelope?** The predictive spread is that
   of a neighbourhood; a tissue whose cell sizes are bimodal (two cell types, moment kurtosis
   near −2) may sit beside library tissues with so broad a spread that no z-score stands out,
   yet no library tissue at all has such a value. The envelope is the library's 0.05–99.95 %
   range of each checked observable and of :data:`ENVELOPE_ONLY`, widened by
   :data:`ENVELOPE_MARGIN` of its span (and by a further ``2 (f − 1)`` margins for an image with
   ``1/f²`` of the library's cell count); 0.14–0.25 % of the shipped static library's own rows
   fall outside it (``benchmarks/library_facts.py``).

:class:`Adequacy` is rebuilt from the library table at load (milliseconds); its two calibrated
thresholds live in the model card.

Examples
--------
>>> import numpy as np, pandas as pd
>>> rng = np.random.default_rng(0)
>>> lib = pd.DataFrame({"a": rng.normal(size=400), "seed": np.arange(400)})
>>> lib["b"] = lib["a"] + 0.05 * rng.normal(size=400)
>>> ad = Adequacy.fit(lib, ["a", "b"], targets=(), k=5)
>>> thr = ad.distance_threshold()
>>> bool(ad.distance({"a": 0.5, "b": 0.5}) < thr), bool(ad.distance({"a": 0.5, "b": -0.5}) > thr)
(True, True)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np
import pandas as pd

from cvtinfer.inference.features import Standardizer, table_matrix

__all__ = ["Adequacy", "PPC_OBSERVABLES", "ENVELOPE_ONLY", "K_MIN", "DISTANCE_LEVEL", "PPC_LEVEL",
           "ENVELOPE_QUANTILE", "ENVELOPE_MARGIN"]

#: Observables the predictive check compares (those the library has), in report order. Not the
#: moment kurtosis of log areas: one merged or split cell in a raw segmentation sends it to ~100
#: in a homogeneous tissue (Moors' octile kurtosis carries the same information robustly).
PPC_OBSERVABLES = ("mean_p", "var_p", "p6", "delta_cvt", "area_cv", "pn_5", "pn_7", "p_q10", "p_q90",
                   "dcvt_q50", "eq", "log_area_moors", "elong_mean", "elong_order")
#: Fewest library rows in a predictive neighbourhood.
K_MIN = 40
#: Fraction of in-model tissues the joint distance flags.
DISTANCE_LEVEL = 0.99
#: Fraction of in-model tissues the predictive check passes.
PPC_LEVEL = 0.98
#: Observables only the envelope checks (beside :data:`PPC_OBSERVABLES`): the tissue-wide order of
#: the cells' two-fold shape function catches an anisotropic stretch the isotropic libraries
#: never make (with it the static library flags 64 % of held-out solids with e_aniso >= 0.15
#: instead of 30 %, isotropic ones unchanged: benchmarks/aniso/bench_tensor.py, iso_flags.csv).
ENVELOPE_ONLY = ("gamma2_order",)
#: Library quantiles that bound the envelope of every checked observable (lower; upper = 1 − it).
ENVELOPE_QUANTILE = 0.0005
#: Widening of the envelope, as a fraction of its span.
ENVELOPE_MARGIN = 0.05
#: Variance floor of the whitening, relative to the mean variance (keeps near-collinear
#: observables from turning measurement noise into distance).
_EIG_FLOOR = 0.01


@dataclass(frozen=True)
class Adequacy:
    """The adequacy test of one library (see the module docstring).

    Build it with :meth:`fit`; calibrate its thresholds once with :meth:`calibrate` (stored in the
    model card and passed back to :meth:`fit`).
    """

    features: list[str]
    targets: tuple
    k: int
    standardizer: Standardizer
    whitener: np.ndarray          # (F, F): whitened = standardised @ whitener
    W: np.ndarray                 # (N, F) whitened library rows
    groups: np.ndarray            # (N,) tissue of every row (its views share it)
    theta: np.ndarray             # (N, T) the library's target values
    theta_span: np.ndarray        # (T,) their ranges
    ppc_names: list[str]
    ppc_values: np.ndarray        # (N, K) the library's values of the checked observables
    n_cells_ref: float            # median cell count of the library's images
    envelope_names: list[str]     # the observables the envelope checks (the PPC's and ENVELOPE_ONLY)
    envelope: np.ndarray          # (2, K') low and high ends of every one's envelope
    calibration: dict = field(default_factory=dict)
    _tree: Any = field(default=None, repr=False, compare=False)

    @classmethod
    def fit(cls, table: pd.DataFrame, features: Sequence[str], *, targets: Sequence[str], k: int = 10,
            calibration: Mapping[str, Any] | None = None) -> "Adequacy":
        """Build the test from a library table (its training rows) and the model's features."""
        from scipy.spatial import cKDTree

        table = table.reset_index(drop=True)
        feats = [f for f in features if f != "e_known"]
        X = table_matrix(table, feats)
        std = Standardizer.fit(X)
        Z = std.transform(X)
        cov = np.cov(Z, rowvar=False).reshape(len(feats), len(feats))
        lam, vec = np.linalg.eigh(cov)
        lam = np.maximum(lam, _EIG_FLOOR * max(float(np.mean(lam)), 1e-12))
        whitener = vec / np.sqrt(lam)
        W = Z @ whitener
        targets = tuple(t for t in targets if t in table)
        theta = table[list(targets)].to_numpy(float) if targets else np.zeros((len(table), 0))
        span = (np.nanmax(theta, axis=0) - np.nanmin(theta, axis=0)) if targets else np.zeros(0)
        names = [o for o in PPC_OBSERVABLES if o in table]
        n_ref = float(np.nanmedian(pd.to_numeric(table["n_cells"], errors="coerce"))) if "n_cells" in table else math.nan
        groups = table["seed"].to_numpy() if "seed" in table else np.arange(len(table))
        env_names = names + [o for o in ENVELOPE_ONLY if o in table and o not in names]
        checked = table_matrix(table, env_names)  # the PPC's columns first
        return cls(features=feats, targets=targets, k=int(min(k, len(table) - 1)), standardizer=std,
                   whitener=whitener, W=W, groups=groups, theta=theta, theta_span=np.where(span > 0, span, 1.0),
                   ppc_names=names, ppc_values=checked[:, :len(names)], n_cells_ref=n_ref,
                   envelope_names=env_names, envelope=_envelope(checked), calibration=dict(calibration or {}),
                   _tree=cKDTree(W))

    # -- the joint distance -----------------------------------------------------------------
    def whiten(self, rows: pd.DataFrame | Mapping[str, Any]) -> np.ndarray:
        """(N, F) whitened features of observation rows."""
        if isinstance(rows, Mapping):
            rows = pd.DataFrame([dict(rows)])
        return self.standardizer.transform(table_matrix(rows, self.features)) @ self.whitener

    def distance(self, row: Mapping[str, Any]) -> float:
        """Mean whitened distance of one observation to its ``k`` nearest library tissues."""
        d, _ = self._tree.query(self.whiten(row), k=self.k)
        return float(np.mean(d))

    def library_distances(self) -> np.ndarray:
        """The same distance for every library row, leaving out the rows of its own tissue."""
        extra = int(np.max(np.unique(self.groups, return_counts=True)[1]))
        d, idx = self._tree.query(self.W, k=min(self.k + extra, len(self.W)))
        same = self.groups[idx] == self.groups[:, None]
        d = np.where(same, np.inf, d)
        d = np.sort(d, axis=1)[:, : self.k]
        return np.mean(d, axis=1)

    def distance_threshold(self) -> float:
        """The calibrated threshold (computed from the library if not in the calibration)."""
        thr = self.calibration.get("distance_threshold")
        if thr is None:
            thr = float(np.quantile(self.library_distances(), DISTANCE_LEVEL))
        return float(thr)

    # -- the predictive check ---------------------------------------------------------------
    def neighbourhood(self, estimate: Mapping[str, Mapping[str, float]], *, exclude_group=None) -> np.ndarray:
        """Indices of library rows whose targets lie inside the inferred intervals (at least
        :data:`K_MIN` nearest, in units of the intervals' half widths)."""
        if not self.targets:
            return np.arange(len(self.W))
        centre = np.array([estimate[t]["value"] for t in self.targets])
        half = np.array([max(0.5 * (estimate[t]["high"] - estimate[t]["low"]), 0.03 * s)
                         for t, s in zip(self.targets, self.theta_span)])
        d = np.sqrt(np.nansum(((self.theta - centre) / half) ** 2, axis=1))  # an unmeasured target does not count
        if exclude_group is not None:
            d = np.where(self.groups == exclude_group, np.inf, d)
        inside = np.flatnonzero(d <= 1.0)
        if len(inside) >= K_MIN:
            return inside
        return np.argsort(d)[:K_MIN]

    def predictive(self, row: Mapping[str, Any], estimate: Mapping[str, Mapping[str, float]], *,
                   exclude_group=None) -> dict[str, dict[str, float]]:
        """Per observable: the image's value, the predictive median and spread, and the z-score."""
        idx = self.neighbourhood(estimate, exclude_group=exclude_group)
        vals = self.ppc_values[idx]
        inflate = self._inflation(row)
        out = {}
        for j, name in enumerate(self.ppc_names):
            v = row.get(name)
            try:
                v = float(v)
            except (TypeError, ValueError):
                continue
            col = vals[:, j][np.isfinite(vals[:, j])]
            if not math.isfinite(v) or len(col) < 5:
                continue
            med = float(np.median(col))
            sd = 1.4826 * float(np.median(np.abs(col - med)))
            sd = max(sd, float(np.std(col)) * 0.25, 1e-6 * max(abs(med), 1.0)) * inflate
            out[name] = {"value": v, "expected": med, "sd": sd, "z": (v - med) / sd}
        return out

    def _inflation(self, row: Mapping[str, Any]) -> float:
        """Fewer cells than the library's images: more sampling noise in every statistic."""
        try:
            n = float(row.get("n_cells"))
        except (TypeError, ValueError):
            n = math.nan
        if math.isfinite(n) and n > 0 and math.isfinite(self.n_cells_ref):
            return math.sqrt(max(1.0, self.n_cells_ref / n))
        return 1.0

    def outside_envelope(self, row: Mapping[str, Any]) -> dict[str, dict[str, float]]:
        """The checked observables outside the library's envelope: value and the envelope's ends."""
        inflate = self._inflation(row)
        out = {}
        for j, name in enumerate(self.envelope_names):
            lo, hi = self.envelope[:, j]
            try:
                v = float(row.get(name))
            except (TypeError, ValueError):
                continue
            if not (math.isfinite(v) and math.isfinite(lo) and math.isfinite(hi)):
                continue
            pad = (inflate - 1.0) * 2.0 * ENVELOPE_MARGIN * (hi - lo)  # noisier statistics of a small image
            if v < lo - pad or v > hi + pad:
                out[name] = {"value": v, "low": float(lo - pad), "high": float(hi + pad)}
        return out

    def z_threshold(self) -> float:
        """The calibrated z-score threshold (default 4 before calibration)."""
        return float(self.calibration.get("ppc_z", 4.0))

    # -- the verdict ------------------------------------------------------------------------
    def assess(self, row: Mapping[str, Any], estimate: Mapping[str, Mapping[str, float]]) -> dict:
        """The adequacy block of an inference result.

        Returns
        -------
        dict
            ``ok``, ``verdict`` (one sentence), ``distance``, ``distance_threshold``, ``ppc``
            (per observable ``value``, ``expected``, ``sd``, ``z``), ``z_threshold``,
            ``failed`` (observables beyond it, worst first) and ``outside_envelope`` (per
            observable outside the library's envelope: ``value``, ``low``, ``high``).
        """
        dist = self.distance(row)
        thr = self.distance_threshold()
        ppc = self.predictive(row, estimate)
        zc = self.z_threshold()
        failed = sorted((n for n, p in ppc.items() if abs(p["z"]) > zc), key=lambda n: -abs(ppc[n]["z"]))
        outside = self.outside_envelope(row)
        far = dist > thr
        ok = not far and not failed and not outside
        if ok:
            verdict = "the model reproduces this tissue"
        else:
            parts = [f"{n} = {o['value']:.3g} {'below' if o['value'] < o['low'] else 'above'} every library "
                     f"tissue's ({o['low']:.3g} to {o['high']:.3g})" for n, o in outside.items()][:2]
            parts += [f"{n} {abs(ppc[n]['z']):.1f} σ {'high' if ppc[n]['z'] > 0 else 'low'}" for n in failed[:3]
                      if n not in outside]
            if far:
                parts.insert(0, f"its observables combine as no library tissue's do "
                                f"(distance {dist:.2f} > {thr:.2f})")
            verdict = "the model does not reproduce this tissue: " + "; ".join(parts)
        return {"ok": ok, "verdict": verdict, "distance": dist, "distance_threshold": thr,
                "ppc": ppc, "z_threshold": zc, "failed": failed, "outside_envelope": outside}

    # -- calibration --------------------------------------------------------------------------
    def calibrate(self, table: pd.DataFrame, oof: pd.DataFrame) -> dict:
        """The thresholds from held-out library tissues: ``oof`` holds out-of-fold estimates
        (columns ``<t>_pred``, ``<t>_low``, ``<t>_high`` per target, row-aligned with ``table``).

        Returns ``{"distance_threshold": ..., "ppc_z": ..., "k": ...}`` (JSON-able, for the card).
        """
        table = table.reset_index(drop=True)
        worst = []
        rng = np.random.default_rng(0)
        rows = rng.choice(len(table), size=min(len(table), 1500), replace=False)
        for i in rows:
            est = {t: {"value": float(oof[f"{t}_pred"].iloc[i]), "low": float(oof[f"{t}_low"].iloc[i]),
                       "high": float(oof[f"{t}_high"].iloc[i])} for t in self.targets}
            ppc = self.predictive(table.iloc[i].to_dict(), est, exclude_group=self.groups[i])
            if ppc:
                worst.append(max(abs(p["z"]) for p in ppc.values()))
        return {"distance_threshold": float(np.quantile(self.library_distances(), DISTANCE_LEVEL)),
                "ppc_z": float(np.quantile(worst, PPC_LEVEL)) if worst else 4.0, "k": int(self.k)}


def _envelope(values: np.ndarray) -> np.ndarray:
    """(2, K) the envelope of every column (see the module docstring); NaN for an empty column."""
    env = np.full((2, values.shape[1]), np.nan)
    for j in range(values.shape[1]):
        col = values[:, j][np.isfinite(values[:, j])]
        if len(col):
            lo, hi = np.quantile(col, [ENVELOPE_QUANTILE, 1.0 - ENVELOPE_QUANTILE])
            pad = ENVELOPE_MARGIN * (hi - lo)
            env[:, j] = lo - pad, hi + pad
    return env
