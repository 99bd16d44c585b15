"""What real tissues vary in that the inference must not depend on: the nuisance of a library.

A library built with a :class:`NuisancePrior` draws, per tissue, the preparation (honeycomb or
random start; what drives it, self-propelled cells or thermal noise on the vertices; its strength
and duration), the biological variability (cell-size
polydispersity, spread of target shape index between cells, junction-tension fluctuations) and,
per image view, the microscope (cell diameter in pixels, blur, junction width, SNR, illumination,
background, junction brightness spread). The inference is then fitted over all of them, i.e.
marginalises over them, and its intervals are calibrated over the whole prior.

:data:`DEFAULT_PRIOR` is what the shipped libraries use; its ranges cover the real images of
``benchmarks/results/real/`` (see ``docs/library.md`` for the table and its provenance). A prior
maps points of the unit cube to values (:meth:`NuisancePrior.values`), so space-filling designs
(:mod:`cvtinfer.calibration.design`) cover it evenly.

How a tissue's values change its scene is :func:`apply`: it reads only what the scene's effects
are, never names: the *preparation* is every phase with an active :class:`sim.Motility`; a
tissue prepared by noise has a :class:`sim.Noise` in its place, one prepared by junction-tension
pulses a :class:`sim.TensionFluctuations`.

Examples
--------
>>> prior = DEFAULT_PRIOR
>>> v = prior.values([0.5] * prior.n_dims)
>>> v["start"], round(v["sigma_area"], 3)
('voronoi', 0.25)
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from cvtinfer.calibration.views import View
from cvtinfer.errors import LibraryError

__all__ = ["Uniform", "LogUniform", "Choice", "NuisancePrior", "DEFAULT_PRIOR", "NO_NUISANCE", "PREPARATIONS", "apply"]


@dataclass(frozen=True)
class Uniform:
    """Uniform on ``[lo, hi]``."""

    lo: float
    hi: float

    def at(self, u: float) -> float:
        return float(self.lo + (self.hi - self.lo) * u)

    def describe(self) -> str:
        return f"uniform {self.lo:g}–{self.hi:g}"


@dataclass(frozen=True)
class LogUniform:
    """Log-uniform on ``[lo, hi]`` (scale parameters: cell size, SNR)."""

    lo: float
    hi: float

    def at(self, u: float) -> float:
        return float(math.exp(math.log(self.lo) + (math.log(self.hi) - math.log(self.lo)) * u))

    def describe(self) -> str:
        return f"log-uniform {self.lo:g}–{self.hi:g}"


@dataclass(frozen=True)
class Choice:
    """One of ``options`` with probabilities ``weights`` (equal by default)."""

    options: tuple
    weights: tuple = ()

    def at(self, u: float):
        w = np.asarray(self.weights or [1.0] * len(self.options), dtype=float)
        edges = np.cumsum(w / w.sum())
        return self.options[int(min(np.searchsorted(edges, u, side="right"), len(self.options) - 1))]

    def describe(self) -> str:
        w = self.weights or (1,) * len(self.options)
        return " / ".join(f"{o} ({x / sum(w):.0%})" for o, x in zip(self.options, w))


#: Keys of a tissue's nuisance values and what they mean (``docs/library.md``).
TISSUE_KEYS = {
    "world": "'paper': the scene's own preparation and uniform cells (every other tissue key "
             "ignored: no variability); 'varied': the other keys as drawn",
    "start": "initial network: 'honeycomb' or 'voronoi' (random)",
    "prep": "what drives the preparation: 'motility' (self-propelled cells, the scene's own), 'noise' "
            "(thermal noise on the vertices at prep_temperature, in place of every active Motility) or "
            "'tension' (pulses of junction tension, TensionFluctuations(prep_tension, prep_tension_tau), in "
            "place of every active Motility: myosin-like activity without crawling)",
    "prep_temperature": "temperature of a 'noise' preparation (sim.Noise; energy units K_A A0^2); drawn for "
                        "every tissue, used only where prep is 'noise' (motility_v0 only where it is 'motility')",
    "prep_tension": "s.d. of the junction-tension pulses of a 'tension' preparation (drawn for every tissue, "
                    "used only where prep is 'tension')",
    "prep_tension_tau": "correlation time of the pulses of a 'tension' preparation (default 1)",
    "motility_v0": "self-propulsion speed of a 'motility' preparation (replaces every active Motility's v0)",
    "prep_scale": "factor on the length of the preparation (every phase with active motility)",
    "sigma_area": "cell-size polydispersity: CV of the per-cell target areas (AreaPolydispersity)",
    "sigma_p0": "relative spread of per-cell target shape index (ShapeDispersion)",
    "tension_sigma": "junction-tension fluctuation s.d. in every phase (TensionFluctuations, tau = 1)",
}
#: Keys of a view's microscope values (keyword arguments of cvtinfer.front.render.render_network).
VIEW_KEYS = ("cell_diameter_px", "blur_px", "junction_width_px", "snr", "illumination", "background",
             "intensity_cv", "noise", "junction_curvature", "junction_texture", "vertex_brightness", "cytoplasm",
             "nuclei", "psf_anisotropy", "psf_angle_deg", "field")


#: What can drive a preparation (the tissue key ``prep``).
PREPARATIONS = ("motility", "noise", "tension")


@dataclass(frozen=True)
class NuisancePrior:
    """Distributions of the nuisance of one tissue and of each of its ``n_views`` image views.

    Parameters
    ----------
    tissue : mapping of str -> distribution
        Keys of :data:`TISSUE_KEYS`; an absent key keeps the scene as it is.
    view : mapping of str -> distribution
        Keys of :data:`VIEW_KEYS` (render settings of each view).
    n_views : int
        Image views per tissue, each with its own draw of ``view``.
    """

    tissue: Mapping[str, Any] = field(default_factory=dict)
    view: Mapping[str, Any] = field(default_factory=dict)
    n_views: int = 2

    def __post_init__(self):
        bad = (set(self.tissue) - set(TISSUE_KEYS)) | (set(self.view) - set(VIEW_KEYS))
        if bad:
            raise LibraryError(f"unknown nuisance key(s) {', '.join(sorted(bad))}; tissue keys: "
                               f"{', '.join(TISSUE_KEYS)}; view keys: {', '.join(VIEW_KEYS)}")
        preps = tuple(getattr(self.tissue.get("prep"), "options", ()))
        unknown = [p for p in preps if p not in PREPARATIONS]
        if unknown:
            raise LibraryError(f"prep option(s) {', '.join(map(repr, unknown))} unknown; expected "
                               f"{', '.join(map(repr, PREPARATIONS))}")
        if "noise" in preps and "prep_temperature" not in self.tissue:
            raise LibraryError("a prior that draws 'noise' preparations must also draw prep_temperature")
        if "tension" in preps and "prep_tension" not in self.tissue:
            raise LibraryError("a prior that draws 'tension' preparations must also draw prep_tension")
        if int(self.n_views) < 1:
            raise LibraryError(f"a tissue needs at least one image view, got n_views={self.n_views}")

    @property
    def n_dims(self) -> int:
        """Dimensions of the unit cube a tissue's values are read from."""
        return len(self.tissue) + self.n_views * len(self.view)

    def values(self, u: Sequence[float]) -> dict:
        """The nuisance values at a point ``u`` of the unit cube (length :attr:`n_dims`).

        Returns ``{tissue key: value, ..., "views": [{view key: value, ...}, ...]}``.
        """
        u = list(u)
        if len(u) != self.n_dims:
            raise LibraryError(f"need {self.n_dims} unit-cube coordinates, got {len(u)}")
        out: dict[str, Any] = {}
        for k, dist in self.tissue.items():
            out[k] = dist.at(u.pop(0))
        if out.get("world") == "paper":
            # the idealised world of the paper: the scene's own start and preparation, no variability
            out = {"world": "paper", **{k: 0.0 for k in ("sigma_area", "sigma_p0", "tension_sigma") if k in out}}
        out["views"] = [{k: dist.at(u.pop(0)) for k, dist in self.view.items()} for _ in range(self.n_views)]
        return out

    def describe(self) -> dict:
        """Plain description for model cards."""
        return {"tissue": {k: d.describe() for k, d in self.tissue.items()},
                "view": {k: d.describe() for k, d in self.view.items()}, "n_views": int(self.n_views)}


#: The shipped libraries' prior. The microscope ranges cover what ``cvtinfer.front.imaging``
#: reads on the real micrographs of ``benchmarks/results/real/imaging_stats.md`` (MDCK, EpiTools,
#: Skeletor: cell diameter 24-60 px, junction profile s.d. 1.0-2.4 px, SNR 2.4-6 (read 0.9x),
#: illumination 0.4-1.0 (read 1.3x), brightness CV 0.24-0.63, texture 0-0.54, vertex brightening
#: 0-0.34 (read 0.66x), junction bow 0.07-0.09 (read 0.88x), PSF anisotropy 0.03-0.29 (read 0.75x),
#: shot noise (peak noise 3.5-8.7 times the background's)) and the clean renderings of the paper's
#: world, with room on both sides.
DEFAULT_PRIOR = NuisancePrior(
    tissue={
        # a third of the tissues in the paper's idealised world, so that tissues close to it are
        # read as well as a library of that world alone reads them
        "world": Choice(("paper", "varied"), (1, 2)),
        "start": Choice(("honeycomb", "voronoi")),
        # real tissues' histories are unknown: active crawling, or fluctuations without
        # persistence; a third of the varied tissues are prepared by thermal noise
        "prep": Choice(("motility", "noise"), (2, 1)),
        "prep_temperature": LogUniform(0.0005, 0.01),
        "motility_v0": Uniform(0.2, 1.0),
        "prep_scale": LogUniform(0.5, 2.0),
        "sigma_area": Uniform(0.0, 0.5),
        "sigma_p0": Uniform(0.0, 0.06),
        "tension_sigma": Uniform(0.0, 0.15),
    },
    view={
        "cell_diameter_px": LogUniform(14.0, 60.0),
        "blur_px": Uniform(0.7, 2.6),
        "junction_width_px": Uniform(1.0, 3.0),
        "snr": LogUniform(2.5, 25.0),
        "illumination": Uniform(0.0, 0.8),
        "background": Uniform(0.02, 0.3),
        "intensity_cv": Uniform(0.1, 0.65),
        "noise": Choice(("gaussian", "poisson")),
        "junction_curvature": Uniform(0.0, 0.12),
        "junction_texture": Uniform(0.0, 0.6),
        "vertex_brightness": Uniform(0.0, 0.5),
        "cytoplasm": Uniform(0.0, 0.1),
        "nuclei": Uniform(0.0, 0.1),
        "psf_anisotropy": Uniform(0.0, 0.4),
        "psf_angle_deg": Uniform(0.0, 180.0),
        # fraction of the 256-cell box in the field of view: 50-256 cells, as in real fields (ForSys
        # 48 cells, EpiTools 94, MDCK 100-160; larger fields only measure better)
        "field": LogUniform(0.2, 1.0),
    },
    n_views=2,
)

#: No nuisance: the scene as it is, measured in the library's fixed default views.
NO_NUISANCE = NuisancePrior(tissue={}, view={}, n_views=1)


def apply(scene, values: Mapping[str, Any]):
    """The scene with one tissue's nuisance values (see :data:`TISSUE_KEYS`).

    Only effects are read: the preparation is every phase with an active Motility; the
    variability becomes tissue effects and a TensionFluctuations in every phase.
    """
    import sim

    changes: dict[str, Any] = {}
    if "start" in values:
        changes["start"] = values["start"]
    phases = list(scene.phases)
    prep = values.get("prep", "motility")
    if prep not in PREPARATIONS:
        raise LibraryError(f"prep must be one of {', '.join(map(repr, PREPARATIONS))}, got {prep!r}")
    for i, ph in enumerate(phases):
        mot = ph.effect("motility")
        if mot is None or not mot.active:
            continue
        effects = ph.effects
        if prep == "noise":  # thermal noise drives it: crawling (and any noise the scene had) give way
            if "prep_temperature" not in values:
                raise LibraryError("a 'noise' preparation needs prep_temperature")
            effects = tuple(sim.Noise(float(values["prep_temperature"])) if e.kind == "motility" else e
                            for e in effects if e.kind != "noise")
        elif prep == "tension":  # pulsing junctions drive it: crawling (and any fluctuations) give way
            if "prep_tension" not in values:
                raise LibraryError("a 'tension' preparation needs prep_tension")
            pulses = sim.TensionFluctuations(float(values["prep_tension"]), float(values.get("prep_tension_tau", 1.0)))
            effects = tuple(pulses if e.kind == "motility" else e for e in effects if e.kind != "tension_fluctuations")
        elif "motility_v0" in values:
            effects = tuple(dataclasses.replace(e, v0=float(values["motility_v0"])) if e.kind == "motility" else e
                            for e in effects)
        steps = ph.steps
        if "prep_scale" in values:
            steps = max(1, int(round(ph.steps * float(values["prep_scale"]))))
        phases[i] = ph.replace(effects=effects, steps=steps)
    sigma = float(values.get("tension_sigma", 0.0) or 0.0)
    if sigma > 0:
        phases = [ph.replace(effects=ph.effects + (sim.TensionFluctuations(sigma, 1.0),))
                  if ph.effect("tension_fluctuations") is None else ph for ph in phases]
    tissue = [e for e in scene.tissue if e.kind not in ("area_polydispersity", "shape_dispersion")]
    if values.get("sigma_area"):
        tissue.append(sim.AreaPolydispersity(float(values["sigma_area"])))
    if values.get("sigma_p0"):
        tissue.append(sim.ShapeDispersion(float(values["sigma_p0"])))
    return scene.replace(phases=tuple(phases), tissue=tuple(tissue), **changes)


def views_for(values: Mapping[str, Any], fallback: Sequence[View]) -> list[View]:
    """The image views of one tissue: its drawn microscope settings, or ``fallback`` if none."""
    drawn = values.get("views") or []
    if not drawn or not any(drawn):
        return list(fallback)
    out = []
    for i, v in enumerate(drawn):
        v = dict(v)
        base = {k: float(v.pop(k)) for k in ("cell_diameter_px", "snr", "blur_px", "junction_width_px") if k in v}
        out.append(View(f"img{i}", **base, extra=tuple(sorted((k, x if isinstance(x, str) else float(x))
                                                               for k, x in v.items()))))
    return out
