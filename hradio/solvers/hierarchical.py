"""Hierarchical radiosity with adaptive refinement (the default solver).

Hanrahan, Salzman & Aupperle (1991), "A rapid hierarchical radiosity algorithm": every patch is
the root of an element tree (:mod:`hradio.hierarchy`); light is exchanged over *links*
receiver <- source placed at the coarsest pair of levels where the transfer is accurate enough
according to a refinement oracle (:mod:`hradio.refine`). The solver alternates (multigridding,
Cohen & Wallace 1993 §7.6):

1. **refine** all links with the current radiosity (:mod:`hradio.hierarchy.refinement`; with
   ``importance="sensors"`` the sensors' importance is solved over the links first and weights
   each link's error, :mod:`hradio.hierarchy.importance`);
2. **sweep**: Jacobi sweeps of gather + push + pull (:mod:`hradio.hierarchy.sweep`), with the
   closure probe (:mod:`hradio.hierarchy.closure`) and Anderson mixing
   (:mod:`hradio.solvers.acceleration`), loosely while refinement goes on, to ``rtol`` at the end;

until the links no longer change; then

3. **final gather** (:mod:`hradio.hierarchy.final_gather`): every leaf gathers over its
   ancestors' links with its own form factors, and the sweeps run again to ``rtol``.

Initial links join every pair of patches that face each other, or, with clustering
(:mod:`hradio.clusters`; Smits et al. 1994, Sillion 1995), the root cluster to itself. The
options are :class:`hradio.solvers.options.HierarchicalOptions`; the statuses are those of
:mod:`hradio.solvers.status`. Python loops run over refinement passes, sweeps and tree levels only.

With ``checkpoint=FILE`` the whole state is written after every round and its sweeps, and
``resume=True`` starts from it (:mod:`hradio.solvers.checkpoint`), ending bit for bit where an
uninterrupted solve would.
"""

from __future__ import annotations

import dataclasses
import pathlib
import time

import numpy as np

from ..hierarchy import Hierarchy, Links
from ..hierarchy.closure import ClusterProbe, scaled_sources, uniform_state
from ..hierarchy.final_gather import final_gather
from ..hierarchy.pushpull import pull
from ..hierarchy.refinement import Refinement, initial_links
from ..hierarchy.sweep import sweep
from ..direct_light import light_statistics
from ..mesh import Elements, patches_of
from ..refine import get_oracle
from ..scene import Scene
from . import checkpoint
from .acceleration import Anderson
from .options import (CLUSTER_MIN_PATCHES, DEFAULT_EPS, LINK_SHARE, LIVE_LINK_OVERHEAD, MIN_AREA_FRACTION,
                      HierarchicalOptions, estimate)
from .state import SolverState, relative_change
from .status import status_message

#: Stopping tolerance of the sweeps between refinement rounds (``rtol`` is met by the last round,
#: or with a final gather by the sweeps after it).
INTERMEDIATE_RTOL = 1e-3
#: Multigridding ends when a refinement round refines fewer than this share of the links: the
#: radiosity then hardly moves any more, and further rounds only nudge a few links that sit at
#: the threshold (each round costs a gather plan, a closure probe and sweeps over *all* links).
#: On the Cornell box at eps 1e-6 the rounds after the first 1.036M links refined 3,300, 449,
#: 188, 84, ... links (0.3 %, 0.04 %, ...): 11 rounds and 45 % of the solve's time for the last
#: 0.4 % of its links. 0 gives the strict rule.
SETTLED_SHARE = 1e-3

__all__ = ["DEFAULT_EPS", "HierarchicalOptions", "estimate", "solve_hierarchical"]

_CLOSURE_STATS = {"max_closure": None, "mean_closure": None, "n_closure_capped": 0, "n_closure_raised": 0,
                  "n_gain_capped": 0, "enclosed_area": 0.0, "n_sources_lowered": 0, "n_sources_raised": 0,
                  "mean_source_scale": 1.0}


class Sweeps:
    """Jacobi sweeps over the current links to a tolerance, counted over the whole solve.

    Each run starts with the furnace probe of the current links (a fourth column of the first
    sweep's gather, with ``closure``), mixes the leaves' (B, Bx) with Anderson acceleration
    (``acceleration="anderson"``), pulls the inner nodes once per sweep and stops at ``tol``,
    at ``max_iterations`` sweeps in all, or when ``callback(SolverState)`` returns True."""

    def __init__(self, h: Hierarchy, clustering, options: HierarchicalOptions, seconds: dict, callback=None):
        self.h, self.clustering, self.options, self.seconds, self.callback = h, clustering, options, seconds, callback
        self.iterations = 0
        self.residuals: list = []
        self.status = "max_iterations"
        self.closure_stats = dict(_CLOSURE_STATS)

    def cluster_gather(self, B, Bx):
        """What the cluster links deliver to every node from (B, Bx), or None without clustering."""
        h, cl = self.h, self.clustering
        if cl is None:
            return None
        B, Bx = scaled_sources(h, B, Bx)  # each leaf's source scale (closure)
        return cl.gather(h.nodes, B, h.tree.n_nodes, Bx=Bx, exposure=h.exposure)

    def run(self, links: Links, tol: float) -> bool:
        """Sweep until the relative change is at most ``tol``; False when stopped before."""
        h, options = self.h, self.options
        probe = None
        if options.closure:  # the furnace probe of the current links (a column of the first sweep)
            t1 = time.perf_counter()
            cluster = None if self.clustering is None else ClusterProbe(h, self.clustering)
            probe = (uniform_state(h)[1] if cluster is None else cluster.Bx1, cluster)
            self.seconds["closure"] += time.perf_counter() - t1
        leaf = h.tree.first_child < 0
        nl = int(leaf.sum())
        mixer = None
        if options.acceleration == "anderson":  # on the leaves' (B, Bx): the inner nodes follow by the pull
            E_leaf = h.nodes.emission[leaf]
            mixer = Anderson(lower=np.concatenate([E_leaf, E_leaf]).ravel())
        while self.iterations < options.max_iterations:
            B, Bx = sweep(h, links, self.cluster_gather(h.B, h.Bx), probe)
            if probe is not None:
                self.closure_stats.update(h.closure_stats)
                probe = None
            res = relative_change(B[leaf], h.B[leaf])
            self.iterations += 1
            self.residuals.append(res)
            if mixer is not None and res > tol:
                x = np.concatenate([h.B[leaf], h.Bx[leaf]]).ravel()
                mixed = mixer.step(x, np.concatenate([B[leaf], Bx[leaf]]).ravel()).reshape(2 * nl, 3)
                B[leaf], Bx[leaf] = mixed[:nl], mixed[nl:]
            h.B, h.Bx = pull(h, B, Bx)  # once per sweep, after any mixing
            if self.callback is not None and self.callback(SolverState(self.iterations, h.B, res)):
                self.status = "stopped"
                return False
            if res <= tol:
                return True
        self.status = "max_iterations"
        return False


def _start(scene: Scene, options: HierarchicalOptions, budgets, seconds: dict, progress_bar, sensors=()):
    """The hierarchy (with its base mesh), the clustering, the initial links and, with
    ``sensors``, their importance: a :class:`~hradio.hierarchy.refinement.Refinement` ready for
    its first round (``budgets``: :meth:`HierarchicalOptions.budgets`)."""
    from ..clusters import Clustering, build_clusters
    from ..exposure import Exposure
    from ..visibility import Visibility

    oracle = get_oracle(options.oracle)
    patches = patches_of(scene)
    base_levels = options.base_levels(scene, patches)
    clustering = options.clustering
    if clustering is None:
        clustering = patches.n_patches > CLUSTER_MIN_PATCHES
    options.check_initial_links(patches.n_patches, clustering)  # before any of them is built
    t_start = time.perf_counter()
    visibility = Visibility(scene, seed=options.seed)
    sampler = Exposure(scene, visibility, seed=options.seed) if options.exposure or options.closure else None
    h = Hierarchy(scene, sampler if options.exposure else None, sampler if options.closure else None, patches=patches)
    min_area = options.min_area
    if min_area is None:
        min_area = MIN_AREA_FRACTION * float(h.nodes.areas.sum())
    if base_levels is not None:
        h.split_to(base_levels)
        if options.min_area is None:  # the leaves are the base mesh (like the dense solver's)
            min_area = float(h.nodes.areas[h.tree.first_child < 0].min())
    roots = slice(0, h.patches.n_patches)  # a base mesh adds nodes below them
    total_power = float((h.nodes.emission[roots] * h.nodes.areas[roots, None]).sum(axis=0).max())
    if scene.lights:  # their first bounce is a source like the emitters, at the leaves' resolution
        total_power = _light_the_hierarchy(h, visibility, oracle, options, total_power, min_area)
    cl = None
    if clustering:
        roots = np.arange(h.patches.n_patches)
        cl = Clustering(build_clusters(h.nodes.vertices[roots], h.nodes.areas[roots], h.nodes.normals[roots]),
                        h.patches.n_patches, visibility, options.n_rays, options.seed,
                        patch_weight=h.nodes.areas[roots] * h.exposure[roots])
        links, n_initial = Links.empty(), 1
    else:
        links = initial_links(h, visibility, options.n_rays, scene.scale)
        n_initial = links.n_links
    seconds["initial_links"] = time.perf_counter() - t_start
    importance = None
    if sensors:  # the sensors' primary rays, once: the importance is solved every round
        from ..hierarchy.importance import Importance, sensor_hits

        importance = Importance(sensor_hits(scene, visibility.mi_scene, sensors, seed=options.seed,
                                            glass=visibility.glass))
        if importance.hits.patch.size == 0:
            import warnings

            from ..errors import HradioWarning

            warnings.warn(f"importance=\"sensors\": none of the {importance.hits.n_rays} primary rays of the scene's "
                          f"{len(sensors)} sensor(s) lands on a surface that reflects or emits, so every receiver is "
                          "weighted alike (as with importance=None); check where the cameras look", HradioWarning,
                          stacklevel=3)
    refinement = Refinement(h, oracle, visibility, links=links, clustering=cl, n_rays=options.n_rays,
                            eps=options.eps, total_power=total_power, min_area=min_area,
                            link_bytes=budgets.link_bytes, link_count=budgets.link_count,
                            max_refinements=options.max_refinements, streams=2 * n_initial, seconds=seconds,
                            progress_bar=progress_bar, live_overhead=LIVE_LINK_OVERHEAD, importance=importance)
    return refinement, sampler, n_initial


def _light_the_hierarchy(h: Hierarchy, visibility, oracle, options: HierarchicalOptions, emitted: float,
                         min_area: float) -> float:
    """The lights' direct irradiance on every node (:mod:`hradio.direct_light`), the leaves split
    where it varies across them (:func:`~hradio.hierarchy.direct.refine_to_direct_light`) and the
    first bounce set as the starting radiosity; returns the total power P the oracle refines
    against: the emitted power plus the reflected direct power (max over channels)."""
    from ..direct_light import DirectLight
    from ..hierarchy.direct import first_bounce, refine_to_direct_light

    h.set_direct_light(DirectLight(visibility.mi_scene, offset=visibility.offset, seed=options.seed,
                                   glass=visibility.glass))

    def reflected():
        leaf = h.tree.first_child < 0
        return (h.nodes.reflectance[leaf] * h.direct[leaf] * h.nodes.areas[leaf, None]).sum(axis=0)

    roots = slice(0, h.patches.n_patches)
    total = float(((h.nodes.emission[roots] * h.nodes.areas[roots, None]).sum(axis=0) + reflected()).max())
    total = max(total, emitted)

    def allowed(radiosity, area):
        return oracle.allowed_error(radiosity, area, eps=options.eps, total_power=total,
                                    total_area=float(h.nodes.areas[roots].sum()))

    refine_to_direct_light(h, allowed, min_area=min_area)
    first_bounce(h)
    return total


def _state(refinement: Refinement, sweeps: Sweeps, sampler, n_initial, rounds, status, max_final_pairs, seconds,
           elapsed) -> dict:
    """Everything a resumed solve needs after a round (:mod:`hradio.solvers.checkpoint`): plain
    numpy and Python values, no drjit or Mitsuba object."""
    cl = refinement.clustering
    light = refinement.h.direct_light
    return {"hierarchy": refinement.h.state(), "refinement": refinement.state(),
            "clustering": None if cl is None else cl.state(),
            "sweeps": {"iterations": sweeps.iterations, "residuals": list(sweeps.residuals), "status": sweeps.status,
                       "closure_stats": dict(sweeps.closure_stats)},
            "rays_traced": refinement.visibility.rays_traced,
            "sampler_rays_traced": None if sampler is None else sampler.rays_traced,
            "direct_light": None if light is None else {"floor": light.floor, "rays_traced": light.rays_traced},
            "importance": None if refinement.importance is None else refinement.importance.state(),
            "n_initial": n_initial, "rounds": rounds, "status": status, "max_final_pairs": max_final_pairs,
            "seconds": dict(seconds), "elapsed": elapsed}


def _restore(scene: Scene, options: HierarchicalOptions, saved: dict, seconds: dict, progress_bar, callback):
    """The solve of a checkpoint's ``saved`` state, as :func:`_start` and the rounds up to it
    left it: the ray scene, the exposure sampler and the oracle rebuilt (their random streams
    are indexed by link and node, so they hold no state but their ray counters)."""
    from ..clusters import Clustering
    from ..exposure import Exposure
    from ..visibility import Visibility

    visibility = Visibility(scene, seed=options.seed)
    visibility.rays_traced = saved["rays_traced"]
    sampler = None
    if options.exposure or options.closure:
        sampler = Exposure(scene, visibility, seed=options.seed)
        sampler.rays_traced = saved["sampler_rays_traced"]
    h = Hierarchy.restore(scene, saved["hierarchy"], sampler if options.exposure else None,
                          sampler if options.closure else None)
    if scene.lights:  # the estimator back, for the nodes later splits make, with its scene-wide
        from ..direct_light import DirectLight  # accuracy floor and its ray count

        h.direct_light = DirectLight(visibility.mi_scene, offset=visibility.offset, seed=options.seed,
                                   glass=visibility.glass)
        h.direct_light.floor = saved["direct_light"]["floor"]
        h.direct_light.rays_traced = saved["direct_light"]["rays_traced"]
    cl = None if saved["clustering"] is None else Clustering.restore(saved["clustering"], visibility)
    r = saved["refinement"]
    importance = None
    if saved.get("importance") is not None:
        from ..hierarchy.importance import Importance

        importance = Importance.restore(saved["importance"])
    refinement = Refinement(h, get_oracle(options.oracle), visibility, links=r["links"], clustering=cl,
                            n_rays=options.n_rays, eps=options.eps, total_power=r["total_power"],
                            min_area=r["min_area"], link_bytes=r["link_bytes"], link_count=r["link_count"],
                            max_refinements=options.max_refinements, streams=r["streams"], seconds=seconds,
                            progress_bar=progress_bar, live_overhead=LIVE_LINK_OVERHEAD, importance=importance)
    refinement.restore(r)
    sweeps = Sweeps(h, cl, options, seconds, callback)
    for name, value in saved["sweeps"].items():
        setattr(sweeps, name, value)
    seconds.update(saved["seconds"])
    return refinement, sampler, sweeps, saved["n_initial"], saved["rounds"], saved["status"]


def solve_hierarchical(scene: Scene, *, callback=None, progress: bool = False, **options):
    """Hierarchical radiosity (Hanrahan et al. 1991) with refinement, multigridding, clustering
    and a final gather; see the module docstring for the algorithm.

    Parameters
    ----------
    scene : Scene
    callback : callable, optional
        ``callback(SolverState)`` after each sweep; return True to stop (status ``"stopped"``).
    progress : bool
        Progress bars (default False).
    **options
        Keyword-only fields of :class:`~hradio.solvers.options.HierarchicalOptions` (``eps``,
        ``max_edge``, ``clustering``, ``rtol``, ``memory_budget``, ...), each with its default
        and meaning documented there.

    Returns
    -------
    hradio.Solution
        With ``status`` one of ``converged``, ``budget``, ``max_refinements``,
        ``max_iterations``, ``stopped`` (:mod:`hradio.solvers.status`).
    """
    from ..progress import progress as progress_report

    opts = HierarchicalOptions(**options)
    oracle = get_oracle(opts.oracle)  # an unknown name fails before anything is computed
    if opts.eps is None:
        opts = dataclasses.replace(opts, eps=oracle.default_eps)
    sensors = opts.check_importance(scene)  # importance="sensors" without a sensor fails here
    budgets = opts.budgets()
    max_final_pairs = budgets.max_final_pairs
    seconds = {"initial_links": 0.0, "refine": 0.0, "links": 0.0, "solve": 0.0, "final_gather": 0.0, "closure": 0.0,
               "calibration": 0.0}
    t_start = time.perf_counter()
    bar = progress_report(description="hierarchical", unit="pass", enabled=progress)
    saved = None
    if opts.checkpoint is not None:
        from ..io import check_output

        check_output(opts.checkpoint, (pathlib.Path(opts.checkpoint).suffix.lower(),), "checkpoint")
        if opts.resume:  # refused before anything is computed if it is another scene's
            saved = checkpoint.read(opts.checkpoint, scene, opts)
    if saved is None:
        refinement, sampler, n_initial = _start(scene, opts, budgets, seconds, bar, sensors)
        sweeps = Sweeps(refinement.h, refinement.clustering, opts, seconds, callback)
        rounds, status = 0, None
        if getattr(oracle, "needs_radiosity", False):  # an oracle relative to the receivers' light
            t0 = time.perf_counter()  # sees it from the initial links first, not only the emitters
            sweeps.run(refinement.links, max(opts.rtol, INTERMEDIATE_RTOL))
            seconds["solve"] += time.perf_counter() - t0
    else:
        refinement, sampler, sweeps, n_initial, rounds, status = _restore(scene, opts, saved, seconds, bar, callback)
        max_final_pairs = saved["max_final_pairs"]
        t_start -= saved["elapsed"]
    h = refinement.h
    last_write = time.perf_counter()
    while status is None:
        # ---- refine with the current radiosity
        outcome = refinement.round()
        # a round that refined only a sliver of the links is the last one (SETTLED_SHARE)
        # (never the first round: it refined with the emission alone, before any light bounced)
        rounds += 1
        settling = outcome.changed and rounds > 1 and outcome.n_refined <= SETTLED_SHARE * refinement.n_all_links()
        # ---- sweep with the current links: loosely while refinement goes on (multigridding
        # only needs the light roughly in place to refine), to rtol once it has stopped; with a
        # final gather to follow, the last round does not sweep at all (the final gather's
        # sweeps meet rtol, and converging the links' own solution first cost a third of the
        # sweeps on the Cornell box's 15,488-leaf mesh)
        final_round = (not outcome.changed or settling or refinement.budget_hit
                       or refinement.passes >= opts.max_refinements)
        t0 = time.perf_counter()
        ok = True
        if not (final_round and opts.final_gather):
            ok = sweeps.run(refinement.links, opts.rtol if final_round else max(opts.rtol, INTERMEDIATE_RTOL))
        seconds["solve"] += time.perf_counter() - t0
        if not ok:  # stopped in the sweeps: the last checkpoint stays the one to resume from
            status = sweeps.status
            break
        if refinement.budget_hit:
            status = "budget"
        elif not outcome.changed or settling:
            status = "converged"
        elif refinement.passes >= opts.max_refinements:
            status = "max_refinements"
        # ---- the round's checkpoint: the whole state, after its sweeps
        if opts.checkpoint is not None and (status is not None
                                            or time.perf_counter() - last_write >= opts.checkpoint_seconds):
            checkpoint.write(opts.checkpoint, _state(refinement, sweeps, sampler, n_initial, rounds, status,
                                                     max_final_pairs, seconds, time.perf_counter() - t_start),
                             scene, opts)
            last_write = time.perf_counter()
    n_final_pairs = 0
    if opts.final_gather and status in ("converged", "budget", "max_refinements"):
        # ---- final gather, then the sweeps to rtol over it (or over the links alone, when it
        # made no pairs: every link already ends on leaves)
        t0 = time.perf_counter()
        n_final_pairs = final_gather(h, refinement.links, max_pairs=max_final_pairs, visibility=refinement.visibility,
                                     n_rays=opts.n_rays, stream_offset=refinement.streams)
        seconds["final_gather"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        if not sweeps.run(refinement.links, opts.rtol):
            status = sweeps.status
        seconds["solve"] += time.perf_counter() - t0
    calibration_stats = {}
    if opts.calibration and refinement.clustering is not None and status in ("converged", "budget", "max_refinements"):
        # ---- calibration: rays read the solution, the links' light is scaled to it, sweeps again
        t0 = time.perf_counter()
        if sampler is None:
            from ..exposure import Exposure

            sampler = Exposure(scene, refinement.visibility, seed=opts.seed)
        ok, calibration_stats = calibrate(h, refinement.links, sweeps, sampler, n_rays=opts.calibration, rtol=opts.rtol)
        if not ok:
            status = sweeps.status
        seconds["calibration"] = time.perf_counter() - t0
    bar.close()
    importance = refinement.importance
    seconds["importance"] = 0.0 if importance is None else importance.seconds
    seconds["refine"] -= seconds["links"] + seconds["importance"]
    seconds["solve"] -= seconds["closure"]
    seconds["total"] = time.perf_counter() - t_start
    return _solution(scene, opts, refinement, sweeps, sampler, status, n_initial, n_final_pairs, seconds,
                     calibration_stats)


solve_hierarchical.options_class = HierarchicalOptions


def calibrate(h: Hierarchy, links: Links, sweeps: Sweeps, sampler, *, n_rays: int, rtol: float):
    """Calibrate the finished solve in ``h`` (:mod:`hradio.hierarchy.calibration`): cast
    ``n_rays`` cosine rays per leaf with ``sampler`` (an :class:`hradio.exposure.Exposure`),
    then up to ``ROUNDS`` times measure the correction from the solution and sweep over
    ``links`` loosely (a round whose correction moved more than the last one's is undone and
    ends them), and sweep to ``rtol``. Returns (whether the sweeps finished, the calibration's
    figures for the stats); ``h.calibration`` keeps the correction."""
    from ..hierarchy.calibration import ROUNDS, Calibration
    from ..hierarchy.gather import irradiance
    from ..hierarchy.sweep import closed_parts

    def links_light(B, Bx):  # the leaves' closed (element, cluster) irradiance, before calibration
        return closed_parts(h, irradiance(h, links, Bx), sweeps.cluster_gather(B, Bx))

    h.calibration = None
    calibration = Calibration(h, sampler, n_rays=n_rays)
    E = np.where((h.tree.first_child < 0)[:, None], h.nodes.emission, 0.0)
    calibration.set_emitted(*links_light(*pull(h, E.copy(), E.copy(), spread=False)))
    rounds = 0
    while rounds < ROUNDS:
        kept = (calibration.correction, calibration.ratio_emitted, calibration.ratio_reflected, calibration.stats)
        change = calibration.measure(h, *links_light(h.B, h.Bx))["calibration_change"]
        if rounds and change > kept[3]["calibration_change"]:  # the rounds drift apart: the last one stays
            calibration.correction, calibration.ratio_emitted, calibration.ratio_reflected, calibration.stats = kept
            break
        rounds += 1
        h.calibration = calibration
        if not sweeps.run(links, max(rtol, INTERMEDIATE_RTOL)):
            return False, {**calibration.stats, "calibration_rounds": rounds}
    return sweeps.run(links, rtol), {**calibration.stats, "calibration_rounds": rounds}


def _direct_irradiance(h: Hierarchy, links: Links, clustering) -> np.ndarray:
    """(n_nodes, 3) irradiance [W/m^2] of every node's exposed part from the emitters alone: one
    sweep of the final links (with their closure) from the state where only the emission shines;
    the leaf rows are set (the per-pixel gather replaces it by light sampling)."""
    leaf = h.tree.first_child < 0
    E = np.where(leaf[:, None], h.nodes.emission, 0.0)
    B_E, Bx_E = pull(h, E.copy(), E.copy(), spread=False)
    extra = None
    if clustering is not None:
        B_c, Bx_c = scaled_sources(h, B_E, Bx_E)
        extra = clustering.gather(h.nodes, B_c, h.tree.n_nodes, Bx=Bx_c, exposure=h.exposure)
    _, Bx1 = sweep(h, links, extra, None, Bx=Bx_E)
    rho = h.nodes.reflectance
    return np.where(rho > 0, (Bx1 - h.nodes.emission) / np.where(rho > 0, rho, 1.0), 0.0)


def _budget_text(refinement: Refinement) -> str:
    """What the status ``budget`` message says ran out, and how to raise it."""
    from ..checks import format_bytes

    if refinement.budget_reason == "links":
        return f"link budget {refinement.link_count} (link_budget, --link-budget) reached"
    memory = refinement.link_bytes / LINK_SHARE
    more = format_bytes(2 * memory).replace(" ", "")
    return (f"memory budget {format_bytes(memory)} reached (the links' share, {format_bytes(refinement.link_bytes)}, "
            f"is spent; raise it with memory_budget=\"{more}\" or --memory-budget {more})")


def _solution(scene, opts: HierarchicalOptions, refinement: Refinement, sweeps: Sweeps, sampler, status, n_initial,
              n_final_pairs, seconds, calibration_stats=None):
    """The :class:`hradio.Solution` of a finished solve: the leaves' radiosity, the stats, the
    status message and the links (kept for inspection)."""
    from ..solution import Solution

    h, cl, links = refinement.h, refinement.clustering, refinement.links
    hidden_all = Links.concatenate(refinement.hidden)
    cluster_hidden = None if cl is None else cl.hidden_links()
    tree = h.tree
    leaves = tree.leaves()
    elements = Elements(*(getattr(h.nodes, f)[leaves] for f in Elements.__dataclass_fields__))
    levels = tree.level
    n_cluster = 0 if cl is None else cl.links.n_links + cluster_hidden.n_links
    residuals = sweeps.residuals
    stats = {
        "n_triangles": scene.n_triangles,
        "n_patches": h.patches.n_patches,
        "n_elements": len(leaves),
        "n_nodes": tree.n_nodes,
        "n_links": links.n_links + hidden_all.n_links + n_cluster,
        "n_element_links": links.n_links + hidden_all.n_links,
        "n_cluster_links": n_cluster,
        "n_hidden_links": hidden_all.n_links + (0 if cl is None else cluster_hidden.n_links),
        "n_negligible_links": 0 if cl is None else cl.n_negligible,
        "n_clusters": 0 if cl is None else cl.ct.n_clusters,
        "clustering": cl is not None,
        "n_initial_links": n_initial,
        "n_rays": refinement.visibility.rays_traced + (0 if sampler is None else sampler.rays_traced),
        "n_exposure_rays": 0 if sampler is None else sampler.rays_traced - (calibration_stats or {}).get("calibration_rays", 0),
        "n_final_gather_pairs": n_final_pairs,
        "n_final_gather_rays": h.n_final_rays,
        **sweeps.closure_stats,
        "calibration_rays": 0, "calibration_regions": 0,
        **(calibration_stats or {}),
        "refinement_passes": refinement.passes,
        "direct_light_splits": refinement.direct_splits,
        "iterations": sweeps.iterations,
        "residuals": residuals,
        "elements_per_level": np.bincount(levels[leaves], minlength=tree.max_level + 1).tolist(),
        "links_per_level": np.bincount(levels[np.concatenate([links.receiver, hidden_all.receiver])],
                                       minlength=tree.max_level + 1).tolist(),
        "min_area": refinement.min_area,
        "eps": opts.eps,
        "importance": opts.importance,
        "importance_sweeps": 0 if refinement.importance is None else refinement.importance.sweeps,
        "n_importance_rays": 0 if refinement.importance is None else refinement.importance.hits.n_rays,
        "seconds": seconds,
    }
    message = status_message(status, refined=True, iterations=sweeps.iterations,
                             residual=residuals[-1] if residuals else float("nan"), rtol=opts.rtol,
                             passes=refinement.passes, settled_share=SETTLED_SHARE,
                             max_refinements=opts.max_refinements, budget=_budget_text(refinement),
                             n_links=refinement.n_all_links())
    h.ensure_direct()
    if h.lit:
        stats.update(light_statistics(h.direct[leaves], h.direct_error[leaves], elements.areas,
                                      h.direct_light.rays_traced))
    sol = Solution(scene=scene, patches=h.patches, tree=tree, leaves=leaves, elements=elements, radiosity=h.B[leaves],
                   direct_irradiance=_direct_irradiance(h, links, cl)[leaves],
                   light_irradiance=h.direct[leaves] if h.lit else None,
                   stats=stats, status=status, message=message, method="hierarchical",
                   exposure=None if not opts.exposure else h.exposure[leaves],
                   options={"eps": opts.eps, "min_area": refinement.min_area, "rtol": opts.rtol,
                            "max_iterations": opts.max_iterations, "max_edge": opts.max_edge, "n_rays": opts.n_rays,
                            "seed": opts.seed, "oracle": opts.oracle, "importance": opts.importance,
                            "clustering": cl is not None,
                            "exposure": bool(opts.exposure), "final_gather": bool(opts.final_gather),
                            "closure": bool(opts.closure), "calibration": opts.calibration,
                            "acceleration": opts.acceleration,
                            "link_budget": refinement.link_count, "memory_budget": int(refinement.link_bytes / LINK_SHARE)})
    # the solver's own copies go as the solution's are made (they would double the links' bytes
    # at the solve's end): the gather plan and final pairs, then the refinement's link parts
    h.plan = h.plan_key = h.final_pairs = None
    refinement.links, refinement.hidden = Links.empty(), []
    sol._links = Links.concatenate([links, hidden_all])
    del links, hidden_all
    sol._cluster_links = None if cl is None else type(cl.links).concatenate([cl.links, cluster_hidden])
    return sol
