"""Options of the hierarchical solver, validated once, and its memory model.

:class:`HierarchicalOptions` groups what ``hradio.solve(scene, method="hierarchical", ...)``
takes (every field a keyword of :func:`hradio.solve`, with its default and its meaning), and
:meth:`HierarchicalOptions.budgets` turns the memory budget into the links' byte budget and the
final gather's pair budget (:class:`Budgets`). :func:`estimate` is the a-priori size model the command line prints before a solve.
Memory in bytes, areas in scene units^2, ``eps`` a fraction of the scene's emitted power.
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np

from ..errors import MemoryBudgetError, OptionError
from ..hierarchy.links import Links
from ..mesh import element_count, longest_edges, patches_of
from ..hierarchy.importance import IMPORTANCE_MODES
from ..refine.hanrahan1991 import BFOracle
from ..scene import Scene

#: Default minimum element area, as a fraction of the total area of all patches.
MIN_AREA_FRACTION = 1e-5
#: Scenes with more patches than this are clustered by default.
CLUSTER_MIN_PATCHES = 512
#: Default refinement threshold of the ``bf`` oracle: a link is refined when it may misplace more
#: than this fraction of the scene's total emitted power. At 1.7e-5 the Cornell box's image at
#: the command line's defaults is no worse than the dense solver's (CIEDE2000 0.948 against
#: 0.952; 2e-5 gave 0.980).
DEFAULT_EPS = BFOracle.default_eps
#: The link-count model of :func:`estimate`, links ~ LINKS_AT_ONE_PATCH * k^LINKS_PATCH_EXPONENT *
#: (eps / DEFAULT_EPS)^-LINKS_EPS_EXPONENT for k patches with the bf oracle: a minimax fit (in
#: log links) to measured solves at the default options, from 4 to 57,192 patches and eps from
#: 5e-6 to 1e-4, clustered and not (the cases and the fit: benchmarks/link_estimate.py and
#: benchmarks/RESULTS.md). Links grow with the patches far slower than k (the clustering keeps
#: distant ones on a few cluster links), and almost as 1 / eps (every link carries at most about
#: eps P / u of power, u the uncertainty of :mod:`hradio.refine.hanrahan1991`).
LINKS_AT_ONE_PATCH = 1.0e4
LINKS_PATCH_EXPONENT = 0.58
LINKS_EPS_EXPONENT = 0.83
#: The factor within which :func:`estimate`'s link count met every measured solve it was
#: fitted to (benchmarks/RESULTS.md): the command line prints the count with the range
#: [links / LINKS_FACTOR, links * LINKS_FACTOR]. A fit, not a bound: another scene may fall outside.
LINKS_FACTOR = 3.0
#: Peak bytes of the solve per byte of its live element links' arrays
#: (:attr:`hradio.hierarchy.links.Links.nbytes`; a cluster link counts as an element link): the
#: arrays themselves, the gather plan and the cluster links' cached sweep geometry that grow with
#: them, the copies made when a round's parts are joined, and the evaluation's temporaries. Measured (benchmarks/memory.py, figures in
#: benchmarks/RESULTS.md). A hidden link (all its rays blocked) costs only its arrays.
LIVE_LINK_OVERHEAD = 8.0
#: Share of the memory budget the links may take (the rest is the final gather's,
#: ``max_final_pairs``, and the node arrays').
LINK_SHARE = 0.75
#: Bytes a live element link costs at the peak (LIVE_LINK_OVERHEAD times its arrays' bytes):
#: the a-priori figure of :func:`estimate` and of the unclustered start's check.
BYTES_PER_LINK = LIVE_LINK_OVERHEAD * Links.bytes_per_link()
#: Bytes per (leaf, link) pair of the final gather (index, link, weight, and the gather's
#: temporaries in the sweeps).
BYTES_PER_FINAL_PAIR = 40.0
#: Bytes per leaf of a base mesh (``max_edge``): the node arrays (geometry, radiosity, exposure,
#: closure) of the leaf and its share of the inner nodes, with the sweeps' temporaries. The
#: final gather's pairs (a few hundred per leaf) have their own budget, ``max_final_pairs``.
BYTES_PER_BASE_LEAF = 2e3
#: Default memory budget: half the available memory, at most this (4 GiB), so that large scenes
#: stay within about 4 GiB on a workstation.
DEFAULT_MEMORY_BUDGET = 4 << 30
#: Values of ``acceleration``.
ACCELERATIONS = ("anderson", None)
#: Largest ``n_rays``: the visibility sampler draws n_rays points per pair in one array, and
#: 4096 rays per link is already far past the point where shadows stop changing.
MAX_RAYS = 4096
#: Largest ``seed``: seeds feed drjit's 32-bit sample streams.
MAX_SEED = 2**32 - 1


@dataclasses.dataclass(frozen=True)
class Budgets:
    """What a solve may spend: ``memory`` (the memory budget, bytes), ``link_bytes`` (what its
    links may cost, ``LINK_SHARE`` of it, as :meth:`hradio.hierarchy.refinement.Refinement.link_cost`
    counts), ``link_count`` (the ``link_budget`` option, or None) and ``max_final_pairs``."""

    memory: int
    link_bytes: int
    link_count: int | None
    max_final_pairs: int

    def links_held(self) -> int:
        """About how many live element links ``link_bytes`` holds (at most ``link_count``)."""
        n = int(self.link_bytes / BYTES_PER_LINK)
        return n if self.link_count is None else min(n, self.link_count)


@dataclasses.dataclass(frozen=True)
class HierarchicalOptions:
    """Options of :func:`hradio.solvers.hierarchical.solve_hierarchical` (all keyword-only there).

    Refinement
    ----------
    eps : float, optional
        Refinement threshold, in the oracle's terms: for ``bf`` a fraction of the scene's total
        emitted power (a link whose estimated error of transferred power exceeds ``eps * P`` is
        refined), for ``relative`` a fraction of each receiver's radiosity. Default: the
        oracle's ``default_eps`` (``bf``: ``DEFAULT_EPS``).
    min_area : float, optional
        No element is split below this area (scene units^2); default ``MIN_AREA_FRACTION`` of
        the total area, or with ``max_edge`` the area of the smallest element of the base mesh.
    max_edge : float, optional
        Base mesh: before refinement every patch is split uniformly until no element edge is
        longer than ``max_edge`` (scene units; the dense solver's mesh of the same ``max_edge``),
        so the leaves are at least that fine; None (default): the leaves are only what the
        refinement makes. The links are still placed hierarchically above the leaves, and the
        final gather gives every leaf its own form factor to each of its ancestors' sources: the
        leaf count sets the image's resolution and ``eps`` the links' accuracy, so the links
        hardly grow with the leaves (Hanrahan et al. 1991, whose minimum area A_eps plays this
        role). A base mesh of more than ``memory_budget / BYTES_PER_BASE_LEAF`` leaves is refused
        with :class:`~hradio.errors.MemoryBudgetError` before anything is computed.
    max_refinements : int
        Refinement passes at most, over all rounds (default 256; each pass goes one level down,
        each round starts again from the top with the new radiosity). Reaching it ends the solve
        with status ``"max_refinements"`` (complete for the links made so far).
    n_rays : int
        Shadow rays per link, and per (leaf, link) pair of the final gather where the link is
        partly visible (default 8).
    seed : int
        Visibility sampler seed: the same seed gives the same links and radiosity bit for bit.
    oracle : str
        Name in :data:`hradio.refine.REFINE_ORACLES` (default ``"bf"``): ``"bf"`` bounds each
        link's power error by eps P (Hanrahan et al. 1991), ``"relative"`` by eps times its
        receiver's radiosity (:mod:`hradio.refine.relative`). ``bf`` is the default because
        ``relative`` makes several times the leaves and links for mixed results on the
        validation cases (benchmarks/RESULTS.md). Either oracle decides from a link's shadow
        rays, and a link it keeps carries fresh ones (:mod:`hradio.hierarchy.refinement`).
    importance : {"sensors", None}
        ``"sensors"``: weight each link's error by how much its receiver matters to what the
        scene's sensors see, the adjoint of the radiosity system solved from the sensors'
        primary rays over the same links (Smits, Arvo & Salesin 1992;
        :mod:`hradio.hierarchy.importance`): what the cameras see is refined finer, what they
        do not see coarser, down to a floor (``IMPORTANCE_FLOOR``: at most 1 / 0.3 times the
        tolerance),
        so the solution stays valid from any view and only its resolution follows the sensors.
        The scene must have a sensor hradio can render (refused with
        :class:`~hradio.errors.OptionError` before anything is computed). None (default): every
        receiver alike. (``hradio render`` turns it on, from all the scene's sensors, unless
        given ``--importance none``.)
    clustering : bool, optional
        Start from one link, the root cluster to itself, over an octree of clusters
        (:mod:`hradio.clusters`; Smits et al. 1994, Sillion 1995) instead of linking every
        facing pair of patches (k^2 links). Default: on for scenes of more than
        ``CLUSTER_MIN_PATCHES`` patches.

    Transport
    ---------
    exposure : bool
        Weigh the push-down and the sources by each element's exposed area fraction
        (:mod:`hradio.exposure`), so that surfaces buried inside solids stay dark and their
        share of the light lands on the exposed part (default True). False gives Hanrahan et
        al.'s plain push.
    final_gather : bool
        After the refinement has converged, let every leaf gather over the links of its
        ancestors with its own form factors (:mod:`hradio.hierarchy.final_gather`) and sweep
        again (default True): leaf closure then holds in enclosures and elements do not inherit
        their parent's geometry; where such a link is partly visible the leaf casts its own
        ``n_rays`` shadow rays to the source.
    closure : bool
        Scale each leaf's cluster irradiance so that its sum of form factors, measured by a
        furnace probe each time the links change, is the leaf's enclosed fraction measured by
        rays (1 where the leaf is enclosed, the share of its hemisphere that sees a patch where
        it also sees an opening), and cap element links where a leaf would amplify light by
        itself; with clustering also scale each leaf's radiosity as the cluster links send it, so
        that what they take from it matches what its own sum leaves to them (reciprocity: in a
        closed scene every source then sends out exactly its power, and the solve keeps the
        energy) (:mod:`hradio.hierarchy.closure`; default True).
    calibration : int
        With clustering: cosine rays per leaf (a square number, at least 4) that read the
        finished solution at their hits; region by region the difference between what they find
        and what the links deliver, where it exceeds the rays' noise, is added to the links'
        light, and the sweeps run again, a few rounds (:mod:`hradio.hierarchy.calibration`;
        its ``DEFAULT_RAYS``, 16, is the usual count). Default 0: none, since on a
        bright white interior (living-room-2) the rounds feed on their own correction and the
        image came out 1.46x too bright (benchmarks/RESULTS.md, "calibration"). Costs 8 bytes a
        ray while it runs.

    Sweeps
    ------
    rtol : float
        Stopping test of the sweeps (max relative change of B, default 1e-6).
    max_iterations : int
        Jacobi sweeps at most, over the whole solve (default 1000).
    acceleration : {"anderson", None}
        ``"anderson"`` (default) mixes each Jacobi sweep with the last few
        (:mod:`hradio.solvers.acceleration`); None gives plain Jacobi sweeps.

    Memory
    ------
    memory_budget : int or str, optional
        Bytes the solve may use: an int, or a string such as ``"4GiB"`` or ``"512MB"``
        (:func:`hradio.checks.byte_size`). Default: half the available memory, at most
        ``DEFAULT_MEMORY_BUDGET`` (4 GiB). Refinement stops (status ``"budget"``, the solution
        complete for the links made so far) before the links would cost more than
        ``LINK_SHARE`` of it: each live link its arrays' bytes times ``LIVE_LINK_OVERHEAD`` (what
        grows with it), each hidden one its arrays' bytes, a cluster link as an element link; the
        final gather's pairs have a quarter; a base mesh or an unclustered start it cannot hold
        is refused before anything is computed.
    max_final_pairs : int, optional
        (leaf, link) pairs the final gather may make (``BYTES_PER_FINAL_PAIR`` each); default:
        what a quarter of the memory budget holds. Links with the fewest leaves below go first.
    link_budget : int, optional
        Also stop refining once the links (element and cluster; a hidden one counts
        ``HIDDEN_LINK_SHARE`` of :mod:`hradio.hierarchy.refinement`) exceed this count (status
        ``"budget"``). Default None: only the memory budget limits them.
    memory_limit : int, optional
        Deprecated name of ``memory_budget`` (a DeprecationWarning; not both).

    Checkpoints
    -----------
    checkpoint : str or path, optional
        File the whole refinement state is written to (atomically) after every refinement
        round and its sweeps (:mod:`hradio.solvers.checkpoint`); None (default): none.
    resume : bool
        With ``checkpoint``: if the file exists, start from the state saved there (refused
        with :class:`~hradio.errors.CheckpointError` if it was written for another scene or
        other options); the solve then ends with the radiosity of an uninterrupted one bit for
        bit. Default False: start from the beginning (and overwrite the file).
    checkpoint_seconds : float
        Write a round's checkpoint only when at least this many seconds have passed since the
        last one (default 0: every round); the last round's is always written.
    """

    eps: float | None = None
    min_area: float | None = None
    max_edge: float | None = None
    max_refinements: int = 256
    n_rays: int = 8
    seed: int = 0
    oracle: str = "bf"
    importance: str | None = None
    clustering: bool | None = None
    exposure: bool = True
    final_gather: bool = True
    closure: bool = True
    calibration: int = 0
    rtol: float = 1e-6
    max_iterations: int = 1000
    acceleration: str | None = "anderson"
    max_final_pairs: int | None = None
    link_budget: int | None = None
    memory_budget: int | str | None = None
    memory_limit: int | None = None
    checkpoint: str | None = None
    resume: bool = False
    checkpoint_seconds: float = 0.0

    def __post_init__(self):
        """Every field checked before anything is computed (:mod:`hradio.checks`): a wrong type
        raises TypeError, a value out of range :class:`~hradio.errors.OptionError`."""
        from .. import checks
        from ..refine import REFINE_ORACLES
        from ..registry import check_choice
        from .state import check_stopping

        checks.real("eps", self.eps, low=0.0, optional=True, hint=" (in the oracle's terms; bf's default "
                    f"{DEFAULT_EPS:g})")
        checks.real("min_area", self.min_area, low=0.0, optional=True, hint=" (scene units^2)")
        checks.real("max_edge", self.max_edge, low=0.0, optional=True, hint=" (scene units)")
        checks.integer("max_refinements", self.max_refinements, low=1)
        checks.integer("n_rays", self.n_rays, low=1, high=MAX_RAYS, hint=" (shadow rays per link)")
        checks.integer("seed", self.seed, low=0, high=MAX_SEED)
        check_choice(self.oracle, REFINE_ORACLES, "refinement oracle")
        if self.importance not in IMPORTANCE_MODES:
            raise OptionError(f"importance must be \"sensors\" (weight the refinement by what the scene's sensors "
                              f"see) or None, got {self.importance!r}")
        for name in ("clustering", "exposure", "final_gather", "closure"):
            checks.boolean(name, getattr(self, name), optional=name == "clustering")
        checks.integer("calibration", self.calibration, low=0, high=MAX_RAYS,
                       hint=" (cosine rays per leaf that calibrate the links; 0: none)")
        if self.calibration and (self.calibration < 4 or round(self.calibration ** 0.5) ** 2 != self.calibration):
            raise OptionError(f"calibration must be a square number of rays per leaf, at least 4 (0: none; 4, 9, 16, "
                              f"25, ...), got {self.calibration!r}")
        check_stopping(self.rtol, self.max_iterations)
        if self.acceleration not in ACCELERATIONS:
            raise OptionError(f"acceleration must be \"anderson\" or None, got {self.acceleration!r}")
        checks.integer("max_final_pairs", self.max_final_pairs, low=0, optional=True)
        checks.integer("link_budget", self.link_budget, low=1, optional=True)
        checks.real("memory_limit", self.memory_limit, low=0.0, optional=True, hint=" (bytes)")
        budget = checks.byte_size("memory_budget", self.memory_budget, optional=True)
        if self.memory_limit is not None:  # the former name: one value, in memory_budget
            if budget is not None:
                raise OptionError("memory_limit is the former name of memory_budget: give memory_budget alone")
            import warnings

            warnings.warn("memory_limit is deprecated: use memory_budget (bytes, or a string such as \"4GiB\")",
                          DeprecationWarning, stacklevel=4)
            budget = int(self.memory_limit)
            object.__setattr__(self, "memory_limit", None)
        object.__setattr__(self, "memory_budget", budget)  # bytes (a frozen dataclass: set once, here)
        if self.checkpoint is not None and not isinstance(self.checkpoint, (str, os.PathLike)):
            raise TypeError(f"checkpoint must be a path or None, got {type(self.checkpoint).__name__}")
        checks.boolean("resume", self.resume)
        if self.resume and self.checkpoint is None:
            raise OptionError("resume=True needs checkpoint=FILE, the checkpoint to resume from")
        checks.real("checkpoint_seconds", self.checkpoint_seconds, low=0.0, low_open=False, hint=" (seconds)")

    def check_importance(self, scene: Scene) -> list:
        """The sensors ``importance="sensors"`` traces (those hradio can render), refused with
        :class:`~hradio.errors.OptionError` when the scene has none; [] when importance is off."""
        if self.importance is None:
            return []
        from ..sensors import is_renderable

        sensors = [s for s in scene.sensors if is_renderable(s)]
        if not sensors:
            what = (f"its {len(scene.sensors)} sensor(s) are none hradio can see through (perspective, "
                    "orthographic or thinlens)") if scene.sensors else "it has no sensor (an MGF file never has one)"
            raise OptionError(f'importance="sensors" weights the refinement by what the scene\'s sensors see, but '
                              f"{what}; add a camera to the scene (scene.sensors, or hradio.sensors.perspective), "
                              "or solve with importance=None")
        return sensors

    def memory(self) -> int:
        """The memory budget in bytes: ``memory_budget``, or half the available memory, at most
        ``DEFAULT_MEMORY_BUDGET``."""
        from .dense import available_memory

        if self.memory_budget is not None:
            return self.memory_budget
        return min(available_memory() // 2, DEFAULT_MEMORY_BUDGET)

    def budgets(self) -> "Budgets":
        """The refinement's and the final gather's budgets (:class:`Budgets`)."""
        limit = self.memory()
        max_final_pairs = self.max_final_pairs
        if max_final_pairs is None:
            max_final_pairs = max(0, int(limit / 4 / BYTES_PER_FINAL_PAIR))
        return Budgets(memory=limit, link_bytes=int(LINK_SHARE * limit), link_count=self.link_budget,
                       max_final_pairs=max_final_pairs)

    def base_levels(self, scene: Scene, patches) -> np.ndarray | None:
        """Subdivision level of every patch for the base mesh (``max_edge``), or None; refuses a
        base mesh the memory budget cannot hold."""
        if self.max_edge is None:
            return None
        from ..mesh import level_for_max_edge

        # Counted in float64 before any level is used: an int64 4^L wraps round to 0 at L = 32.
        n_base = element_count(longest_edges(scene.vertices[patches.triangle]), self.max_edge)
        limit = self.memory()
        if n_base * BYTES_PER_BASE_LEAF > limit:
            raise MemoryBudgetError(
                f"max_edge {self.max_edge:g} makes a base mesh of {n_base:.4g} elements, about "
                f"{n_base * BYTES_PER_BASE_LEAF / 2**30:.3g} GiB of element arrays, more than the "
                f"{limit / 2**30:.2f} GiB allowed (memory_budget); use a larger max_edge, or none (the "
                "refinement then makes the leaves it needs)")
        return level_for_max_edge(scene, patches.triangle, self.max_edge)

    def check_initial_links(self, n_patches: int, clustering: bool) -> None:
        """Without clustering the solve starts from a link for every facing pair of patches,
        up to k (k - 1) for k patches, all built at once: refuse a start that the memory budget
        cannot hold (BYTES_PER_LINK each), before it is built."""
        if clustering:
            return
        n = float(n_patches) * (n_patches - 1)
        limit = self.memory()
        if n * BYTES_PER_LINK > limit:
            raise MemoryBudgetError(
                f"without clustering the {n_patches} patches start from up to {n:.3g} links, about "
                f"{n * BYTES_PER_LINK / 2**30:.3g} GiB, more than the {limit / 2**30:.2f} GiB allowed "
                "(memory_budget); turn clustering on (clustering=True, --clustering on)")

    def as_dict(self) -> dict:
        """The options as a plain dict (what :attr:`hradio.Solution.options` records)."""
        return dataclasses.asdict(self)


def estimate(scene: Scene, *, eps: float | None = DEFAULT_EPS, clustering: bool | None = None) -> dict:
    """Rough a-priori size of a hierarchical solve: ``patches``, ``links`` (the model of
    ``LINKS_AT_ONE_PATCH``; without clustering at least the k (k - 1) initial links),
    ``links_range`` (links divided and multiplied by ``LINKS_FACTOR``, the spread of the measured
    solves about the model), ``memory_gib`` (peak memory of the links, ``BYTES_PER_LINK`` each)
    and ``clustering`` (resolved as the solve does). A fit to measured runs, not a bound."""
    from .. import checks

    eps = DEFAULT_EPS if eps is None else checks.real("eps", eps, low=0.0)
    k = int(patches_of(scene).n_patches)
    if clustering is None:
        clustering = k > CLUSTER_MIN_PATCHES
    links = LINKS_AT_ONE_PATCH * max(k, 1) ** LINKS_PATCH_EXPONENT * (eps / DEFAULT_EPS) ** -LINKS_EPS_EXPONENT
    if not clustering:
        links = max(links, float(k) * (k - 1))
    return {"patches": k, "links": links, "links_range": (links / LINKS_FACTOR, links * LINKS_FACTOR),
            "memory_gib": links * BYTES_PER_LINK / 2**30, "clustering": clustering}
