"""Libraries over the stretch tensor: a design over ``(p0, e, e_aniso)``, views at random angles.

The anisotropic scenes (:class:`sim.effects.AnisoStaticStretch`) stretch along the box axes; the
direction θ of the image is never simulated. Instead every image view of a tissue is rendered
from the tissue *turned* by its own random angle (:func:`render_turned`: the periodic tiling,
rotated about the box centre, cropped to a window of the box's area), so the library sees
stretches at every angle on the pixel grid and the inference learns nothing from the pixel axes.
Its observables then carry the truth in the image's frame: ``e1 >= e2`` (principal stretches of
:func:`sim.effects.affine.image_deformation`) and ``theta_deg``, the axis of ``e1`` (box axis plus
the view's turn), ``atan2(dy, dx)`` in pixel coordinates (x = column, y = row), in ``[0, 180)``.

Pieces, each used through the public calibration API:

* :func:`aniso_design` -- a scrambled Sobol design over ``p0``, ``e``, ``e_aniso`` (a fraction of
  tissues exactly isotropic), the nuisance prior and one turn per view; ``e_aniso`` and the turns
  travel in the design points' nuisance values;
* :func:`run_aniso_job` -- the job of one tissue (the scene at its ``e_aniso``, simulated, each
  view turned, rendered over its field of view, then segmented like a user's raw image and
  measured again from its exact label image), for :func:`cvtinfer.calibration.build.calibrate`;
* :func:`build_aniso_library` -- calibrate, then finalise the card with the tensor targets, one
  model per input class (:func:`finalize_tensor_card`, :mod:`cvtinfer.inference.tensor`).
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from cvtinfer.calibration.design import DesignPoint
from cvtinfer.calibration.nuisance import DEFAULT_PRIOR, NuisancePrior
from cvtinfer.errors import LibraryError

__all__ = ["AnisoRanges", "aniso_design", "with_anisotropy", "tensor_truth", "tile_periodic", "render_turned",
           "run_aniso_job", "build_aniso_library", "finalize_tensor_library", "finalize_tensor_card",
           "wrap_half_turn"]


@dataclass(frozen=True)
class AnisoRanges:
    """Ranges of a tensor library's design.

    Parameters
    ----------
    p0, e, e_aniso : (lo, hi)
        Uniform ranges of the target shape index, the areal stretch and the anisotropy
        (:class:`sim.effects.AnisoStaticStretch`).
    isotropic_fraction : float
        Fraction of tissues with ``e_aniso = 0`` exactly (so that isotropic tissues are in the
        library, and read as such).
    """

    p0: tuple = (3.6, 4.8)
    e: tuple = (0.0, 0.4)
    e_aniso: tuple = (0.0, 0.25)
    isotropic_fraction: float = 0.2

    def __post_init__(self):
        for name in ("p0", "e", "e_aniso"):
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi) and hi >= lo):
                raise LibraryError(f"{name}: need a range (lo, hi) with hi >= lo, got {(lo, hi)}")
        if not 0.0 <= self.isotropic_fraction < 1.0:
            raise LibraryError(f"isotropic_fraction must be in [0, 1), got {self.isotropic_fraction}")

    def e_aniso_at(self, u: float) -> float:
        """The anisotropy at unit-cube coordinate ``u``: 0 below the isotropic fraction, then uniform."""
        f = self.isotropic_fraction
        if u < f:
            return 0.0
        lo, hi = self.e_aniso
        return lo + (hi - lo) * (u - f) / (1.0 - f)

    def describe(self) -> dict:
        return {"p0": list(self.p0), "e": list(self.e), "e_aniso": list(self.e_aniso),
                "isotropic_fraction": self.isotropic_fraction}


def aniso_design(n: int, *, ranges: AnisoRanges = AnisoRanges(), prior: NuisancePrior = DEFAULT_PRIOR,
                 seed: int = 0) -> list[DesignPoint]:
    """``n`` tissues on a scrambled Sobol sequence over ``(p0, e, e_aniso)``, the prior and one turn per view.

    The nuisance values of each point hold ``e_aniso`` and, in every view, ``rotation_deg``
    (uniform in [0, 180)).

    Examples
    --------
    >>> pts = aniso_design(8, seed=1)
    >>> len(pts), sorted(k for k in pts[0].nuisance if k in ("e_aniso", "views"))
    (8, ['e_aniso', 'views'])
    >>> 0 <= pts[0].nuisance["views"][0]["rotation_deg"] < 180
    True
    """
    from scipy.stats import qmc

    if int(n) < 1:
        raise LibraryError(f"a design needs at least one tissue, got {n}")
    d = 3 + prior.n_dims + prior.n_views
    m = int(np.ceil(np.log2(max(int(n), 2))))
    u = qmc.Sobol(d, scramble=True, seed=int(seed)).random_base2(m)[: int(n)]
    pts = []
    for i, row in enumerate(u):
        values = prior.values(row[3:3 + prior.n_dims])
        turns = row[3 + prior.n_dims:]
        if not values["views"] or not any(values["views"]):
            values["views"] = [{} for _ in range(prior.n_views)]
        for view, t in zip(values["views"], turns):
            view["rotation_deg"] = float(180.0 * t)
        values["e_aniso"] = round(ranges.e_aniso_at(float(row[2])), 10)
        p0 = ranges.p0[0] + (ranges.p0[1] - ranges.p0[0]) * row[0]
        e = ranges.e[0] + (ranges.e[1] - ranges.e[0]) * row[1]
        pts.append(DesignPoint(key=(i,), p0=round(float(p0), 10), e=round(float(e), 10), replicate=i,
                               nuisance=values))
    return pts


def with_anisotropy(scene, e_aniso: float):
    """The scene with every effect that has an anisotropy (``with_anisotropy``) at ``e_aniso``.

    Raises
    ------
    LibraryError
        If ``e_aniso`` is not 0 and no effect of the scene has an anisotropy.
    """
    found = False
    phases = []
    for ph in scene.phases:
        effects = []
        for eff in ph.effects:
            if hasattr(eff, "with_anisotropy"):
                eff, found = eff.with_anisotropy(float(e_aniso)), True
            effects.append(eff)
        phases.append(ph.replace(effects=tuple(effects)))
    if not found and e_aniso != 0:
        raise LibraryError(f"scene {scene.name!r} has no anisotropic stretch to set e_aniso = {e_aniso} on")
    return scene.replace(phases=tuple(phases))


def wrap_half_turn(deg):
    """Angles (degrees) wrapped into ``[-90, 90)`` (differences of axes)."""
    return (np.asarray(deg, dtype=np.float64) + 90.0) % 180.0 - 90.0


def tensor_truth(scene) -> dict:
    """``e_aniso``, ``e1``, ``e2`` and the box-frame axis ``theta_box_deg`` of a scene's image."""
    from sim.effects.affine import image_deformation, principal_stretches

    F = image_deformation(scene)
    e1, e2, theta = principal_stretches(F)
    ratio = (1.0 + e1) / (1.0 + e2)
    return {"e_aniso": math.sqrt(ratio) - 1.0, "e1": e1, "e2": e2, "theta_box_deg": theta}


def tile_periodic(net, reach: int = 1):
    """The open network of the ``(2 reach + 1)²`` periodic copies of a periodic network around its box.

    Vertices shared between copies are merged exactly (by vertex and lattice image, no tolerance).
    """
    from cvtinfer.geometry.network import Network
    from cvtinfer.geometry.polygon import ring_coordinates

    if not net.periodic:
        raise ValueError("tile_periodic needs a periodic network")
    space = net.space
    cv = np.asarray(net.cell_vertices)
    offsets = np.asarray(net.cell_offsets)
    verts = np.asarray(net.vertices)
    first = verts[cv[offsets[:-1]]]
    xy = ring_coordinates(net) + np.repeat(first, np.diff(offsets), axis=0)
    img = np.rint(space.fractional(xy - verts[cv])).astype(np.int64)
    lattice = space.lattice
    all_xy, keys = [], []
    span = 2 * reach + 3 + int(np.abs(img).max())
    for i in range(-reach, reach + 1):
        for j in range(-reach, reach + 1):
            all_xy.append(xy + i * lattice[0] + j * lattice[1])
            ki, kj = img[:, 0] + i + span, img[:, 1] + j + span
            keys.append((cv * (2 * span + 1) + ki) * (2 * span + 1) + kj)
    all_xy, keys = np.concatenate(all_xy), np.concatenate(keys)
    _, first_of, inverse = np.unique(keys, return_index=True, return_inverse=True)
    n_copies = (2 * reach + 1) ** 2
    sides = np.tile(np.diff(offsets), n_copies)
    tiled_offsets = np.concatenate([[0], np.cumsum(sides)]).astype(np.int64)
    return Network(all_xy[first_of], inverse.astype(np.int64), tiled_offsets)


def render_turned(net, rotation_deg: float, *, field: float = 1.0, **render):
    """Render a periodic network turned by ``rotation_deg`` (counter-clockwise in x, y).

    The periodic tiling is rotated about the box centre and cropped to the centred square of the
    box's area, so the image holds as many cells as the box and every direction of the tissue is
    turned by the same angle (in pixel coordinates, x = column, y = row).

    Parameters
    ----------
    net : Network
        Periodic.
    rotation_deg : float
    field : float, default 1
        Fraction of the box's area the image shows (a field of view with fewer cells, as the
        nuisance prior's ``field`` draws; the periodic tiling makes every place alike, so the
        window stays centred).
    **render
        Keyword arguments of :func:`cvtinfer.front.render.render_network` (``seed`` included).

    Returns
    -------
    cvtinfer.front.render.Rendered
    """
    from cvtinfer.front.render import render_network
    from cvtinfer.geometry.network import Network

    space = net.space
    lattice = space.lattice
    centre = 0.5 * (lattice[0] + lattice[1])
    if not 0.0 < float(field) <= 1.0:
        raise ValueError(f"field must be in (0, 1], got {field!r}")
    side = math.sqrt(space.area * float(field))
    # the tiling must cover the window's circumscribed disc, padded by a few cells
    radius = side / math.sqrt(2.0) + 4.0 * math.sqrt(space.area / net.n_cells)
    height = min(space.ly, space.area / math.hypot(*lattice[1]))
    tiled = tile_periodic(net, reach=max(1, int(math.ceil(radius / height - 0.5))))
    a = math.radians(float(rotation_deg))
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    turned = Network((np.asarray(tiled.vertices) - centre) @ rot.T + centre, tiled.cell_vertices, tiled.cell_offsets)
    window = (centre[0] - side / 2, centre[1] - side / 2, centre[0] + side / 2, centre[1] + side / 2)
    return render_network(turned, window=window, **render)


def _views(job_views: Sequence[Mapping[str, Any]]):
    from cvtinfer.calibration.views import View

    out = []
    for v in job_views:
        extra = dict(tuple(x) for x in v.get("extra", ()))
        turn = float(extra.pop("rotation_deg", 0.0))
        out.append((View(**{**v, "extra": tuple(extra.items())}), turn))
    return out


def run_aniso_job(job: Mapping[str, Any]) -> dict:
    """Simulate and measure one tissue of a tensor design (a job of :func:`cvtinfer.calibration.build.make_jobs`).

    The scene takes the design point's ``e_aniso``; the exact periodic network gives a row
    (view ``"exact"``, ``input = "network"``, box frame) and every image view is rendered turned
    by its ``rotation_deg`` over its ``field`` of the box, then measured twice: the micrograph
    segmented like a user's image (``input = "raw"``) and the rendering's exact label image
    (``input = "labels"``). Rows carry the tensor truth in
    their own frame (``e_aniso, e1, e2, theta_deg, rotation_deg``) and ``theta_offset_deg``, the
    true axis minus the measured elongation axis, in ``[-90, 90)``.

    Returns
    -------
    dict
        As :func:`cvtinfer.calibration.build.run_job`.
    """
    import sim

    from cvtinfer import __version__
    from cvtinfer.calibration.jobs import labels
    from cvtinfer.errors import CvtinferError
    from cvtinfer.front.measurement import image_observables
    from cvtinfer.geometry.network import Network
    from cvtinfer.observables.summary import measure

    t0 = time.process_time()
    truth = dict(job["truth"])
    try:
        scene = with_anisotropy(sim.Scene.from_dict(job["scene"]), float(truth.get("e_aniso", 0.0)))
        net = Network.from_tissue(sim.simulate(scene))
    except (sim.SimulationError, CvtinferError) as exc:
        return {"key": job["key"], "rows": [], "error": f"{type(exc).__name__}: {exc}", "cpu_s": time.process_time() - t0}
    tensor = tensor_truth(scene)
    rows = []

    def add(name, kind, settings, turn, obs):
        theta = (tensor["theta_box_deg"] + turn) % 180.0
        rows.append({"view": name, "input": kind, **settings, "rotation_deg": turn, "theta_deg": theta,
                     "theta_offset_deg": float(wrap_half_turn(theta - obs["elong_axis_deg"])),
                     **{k: _plain(v) for k, v in obs.items()}})

    add("exact", "network", {"cell_diameter_px": 0.0, "snr": math.inf}, 0.0, measure(net))
    for i, (view, turn) in enumerate(_views(job["views"]), start=1):
        settings = view.settings()
        try:
            rendered = render_turned(net, turn, **settings, seed=(int(job["measure_seed"]) + i) % (2**63))
        except (CvtinferError, ValueError):
            continue
        # one rendering, two rows: the micrograph segmented and its exact label image
        # (as cvtinfer.calibration.views.measure_views does for isotropic libraries)
        for kind, image in (("raw", rendered.image), ("labels", rendered.labels)):
            try:
                add(view.name, kind, settings, turn, image_observables(image, kind=kind))
            except (CvtinferError, ValueError):
                continue
    if not any(r["view"] != "exact" for r in rows):
        return {"key": job["key"], "rows": [], "error": "no view of the tissue could be segmented",
                "cpu_s": time.process_time() - t0}
    base = {**truth, **labels(scene), "e_aniso": tensor["e_aniso"], "e1": tensor["e1"], "e2": tensor["e2"],
            "start": scene.start, "sim_seed": scene.seed, "n_cells_sim": scene.n_cells}
    tail = {"version": __version__, "sim_version": sim.__version__, "scene_hash": scene.hash(),
            "protocol_hash": job["protocol"]}
    return {"key": job["key"], "rows": [{**base, **r, **tail} for r in rows], "cpu_s": time.process_time() - t0}


def _plain(v):
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        return v.item()
    return v


def build_aniso_library(out, *, n: int = 256, scene: Any = "aniso_static", ranges: AnisoRanges = AnisoRanges(),
                        prior: NuisancePrior = DEFAULT_PRIOR, seed: int = 0, workers: int | None = None,
                        resume: bool = False, progress: bool = True, overrides: Mapping[str, Any] | None = None,
                        method: str = "gbr", k: int = 10):
    """Build, fit and calibrate a stretch-tensor library (CSV, card, trees).

    Parameters
    ----------
    out : path
        Library CSV to write (its card and trees go beside it).
    n : int
        Tissues (a power of two keeps the Sobol design balanced).
    scene : str, path or sim.Scene
        A scene with an anisotropic stretch (default the built-in ``aniso_static``).
    ranges, prior, seed
        The design (:func:`aniso_design`).
    workers, resume, progress, overrides
        As :func:`cvtinfer.calibration.build.calibrate`.
    method, k
        The inference model (:func:`finalize_tensor_library`).

    Returns
    -------
    cvtinfer.inference.library.Library
    """
    from cvtinfer.calibration.build import calibrate

    design = aniso_design(n, ranges=ranges, prior=prior, seed=seed)
    info = {"kind": "sobol+aniso", "ranges": ranges.describe(), "prior": prior.describe(), "seed": int(seed),
            "rotation": "uniform 0-180 deg per view"}
    path = calibrate(scene, out, design=design, design_info=info, workers=workers, resume=resume, progress=progress,
                     overrides=overrides, job_fn=run_aniso_job)
    return finalize_tensor_library(path, method=method, k=k)


def finalize_tensor_library(path, *, method: str = "gbr", k: int = 10, targets: Sequence[str] | None = None):
    """Fit, calibrate and cross-validate a built tensor library and write its card and trees
    (:func:`finalize_tensor_card` on the library at ``path``).

    Returns
    -------
    cvtinfer.inference.library.Library
    """
    from cvtinfer.inference.library import Library

    path = Path(path)
    lib = Library.read(path)
    try:
        finalize_tensor_card(lib, method=method, k=k, targets=targets)
    except LibraryError as exc:
        raise LibraryError(exc.message, path=path) from None
    lib.save(path)
    return lib


def finalize_tensor_card(lib, *, method: str = "gbr", k: int = 10, targets: Sequence[str] | None = None) -> dict:
    """Fit, calibrate and cross-validate a tensor library in memory; returns its card's ``tensor`` block.

    The card's ``inference.extra_features`` are the anisotropy invariants of
    :data:`~cvtinfer.inference.tensor.TENSOR_FEATURES` the table has; the targets are e, p0,
    p0_eff, the library's varied nuisance targets and
    :data:`~cvtinfer.inference.tensor.TENSOR_TARGETS`. The ``tensor`` block holds the θ
    calibration and the anisotropy test (:func:`cvtinfer.inference.tensor.calibrate_isotropy`,
    from geometry and with e known) of the raw model and, in ``by_input``, those of the model of
    each other input class (label images).

    Raises
    ------
    LibraryError
        If the table lacks the tensor columns.
    """
    from cvtinfer.inference.finalize import default_targets
    from cvtinfer.inference.tensor import TENSOR_FEATURES, TENSOR_TARGETS, THETA_AXIS, calibrate_theta

    table = lib.training_table
    missing = [t for t in (*TENSOR_TARGETS, "theta_offset_deg") if t not in table]
    if missing:
        raise LibraryError(f"not a tensor library: lacks column(s) {', '.join(missing)}")
    inf = dict(lib.card.get("inference", {}))
    inf["extra_features"] = [f for f in TENSOR_FEATURES if f in table]
    lib.card["inference"] = inf
    # the model of every other input class (label images) gets the same anisotropy invariants:
    # Library.for_input starts a class's settings from its inference_by_input block
    by_input_inf = dict(lib.card.get("inference_by_input") or {})
    for kind in lib.inputs:
        if kind != lib.input_kind:
            by_input_inf[kind] = {**by_input_inf.get(kind, {}), "extra_features": list(inf["extra_features"])}
    if by_input_inf:
        lib.card["inference_by_input"] = by_input_inf
    lib.card["tensor"] = {"axis": THETA_AXIS}  # marks the library; calibrated by finalize
    if targets is None:
        targets = (*default_targets(table), *TENSOR_TARGETS)
    lib.finalize_card(method=method, k=k, targets=targets)
    ten = lib.card["tensor"]  # the θ calibration of the raw model (finalize's hook)
    ten["isotropy"] = _isotropy_tests(lib)
    by_input = {}
    for kind in lib.inputs:
        if kind != lib.input_kind:
            # the child's card shares this tensor block (Library.for_input copies the card shallowly)
            child = lib.for_input(kind)
            block = calibrate_theta(child.training_table, child.model(), k=int(child.card["inference"]["k"]))
            block["isotropy"] = _isotropy_tests(child)
            by_input[kind] = block
    if by_input:
        ten["by_input"] = by_input
    return ten


def _isotropy_tests(lib) -> dict:
    """The anisotropy test of ``lib``'s model from geometry (``plain``) and with e known (``e_known``)."""
    from cvtinfer.inference.tensor import calibrate_isotropy

    inf = lib.card["inference"]
    out = {}
    for name, suffix, feats in (("plain", "", inf["features"]), ("e_known", "_e_known", [*inf["features"], "e_known"])):
        out[name] = calibrate_isotropy(lib.training_table, method=inf["method"], features=feats, k=int(inf["k"]),
                                       calibration=inf["calibration" + suffix], condition_on_e=bool(suffix),
                                       phase_by=inf.get("phase_by", "p0_eff"))
    return out
