"""Calibration: the light the links deliver, measured region by region against cosine rays that
read the solution, and corrected to what the rays find.

Every leaf's irradiance H [W/m^2] is a gathering integral over its hemisphere,
H = integral B(y(x, w)) cos / pi dw, and n cosine-distributed rays from stratified points on the
leaf estimate its area mean without bias: (1/n) sum_k B_x(hit_k), B_x the exposed radiosity of
the leaf each ray hits, 0 for a miss or a buried point (the gathering random walk of stochastic
radiosity; Neumann, Feda, Kopp & Tobler 1995, "A new stochastic radiosity method for highly
complex scenes"; Bekaert 1999, "Hierarchical and stochastic algorithms for radiosity", ch. 4).
The links evaluate the same integral with their form-factor models: element links to their
quadrature, cluster links by the far field (Sillion 1995; Smits, Arvo & Greenberg 1994) with 8
visibility rays each. Where the link budget leaves cluster links coarse, they are off region by
region by up to several times, both ways (benchmarks/RESULTS.md, "calibration"), while the closure
(:mod:`.closure`) makes only their sum of form factors right, not the weight of each source.

After the solve (clustered solves only: without cluster links the element links are right to
their quadrature), the leaves are grouped into *regions*: cells of a grid by the dominant axis
and sign of the leaf's normal, the cells doubled in size until a region holds at least
``MIN_REGION_RAYS`` rays (leaves left over at the largest cell join the nearest region of their
bucket). In each region, for the emitted light E and the reflected light B - E apart, the rays'
area sum N is set against the links' D. A region whose rays differ from D by more than Z
standard errors gives its leaves the difference: the emitted light's on their cluster part
(element links carry an emitter's light right), the reflected light's on all of it, as a ratio
r = 1 + (N - D) / S of the part S it scales, bounded to [MIN_RATIO, MAX_RATIO]. The test and
the estimate come from the two halves of the rays, each deciding for the other's estimate
(cross-fitting: the same rays for both keep the differences that came out large by chance, a
bias where a few bright hits carry the estimate, a slit or a small light).

The sweeps then add to each leaf's link irradiance the correction (r_E - 1) H_c(E) +
(r_R - 1) H_R, H_R the links' reflected light of the solution the rays read, a fixed source
term for the sweeps (which therefore converge as the links' own transport does), and the rays
read the new solution: ``ROUNDS`` rounds, fewer if the corrections drift apart instead of
settling. In a closed furnace (B = E / (1 - rho) everywhere) every ray reads the same
radiosity, the rays find what the closed links deliver and nothing changes. Ratios are
dimensionless, corrections in W/m^2.

The solver runs it only when asked (``calibration=16``; the default 0 is none): on a white,
closed interior (living-room-2, reflectances near 0.8) the rounds fed on their own correction,
since the rays read the corrected, brighter solution and found still more light than the links
deliver from it, and the image came out 1.46x too bright (benchmarks/RESULTS.md, "calibration").
"""

from __future__ import annotations

import numpy as np

from .nodes import Hierarchy
from .tree import locate

#: Rays per leaf (the solver's ``calibration`` option gives it; a square number, the points
#: are stratified; at least 4, two for each half).
DEFAULT_RAYS = 16
#: A region holds at least this many rays: the standard error of its ratio is about
#: cv / sqrt(MIN_REGION_RAYS), cv the spread of what single rays read (1-2 in an interior).
MIN_REGION_RAYS = 4096
#: Rays that must carry a half's estimate, as its effective number max(N, D) N / (the sum of the
#: squared contributions) (for N >= D the usual (sum of contributions)^2 / sum of their squares;
#: below, the rays of the same size the links' sum D needs): where a few bright hits carry it (a
#: light seen through a gap, a small light) the standard error from the same rays is itself too
#: noisy to test against.
MIN_EFFECTIVE_RAYS = 64
#: Standard errors (of half the rays) that a region's difference must exceed to be corrected.
Z = 3.0
#: Bounds of a region's ratio.
MIN_RATIO, MAX_RATIO = 0.125, 8.0
#: Whether the emitted light's cluster part is calibrated too (r_E; else r_E = 1).
EMITTED = True
#: Measurements of the corrections at most, each followed by sweeps.
ROUNDS = 4
#: The finest grid cell, as a fraction of the scene's bounding-box diagonal.
FINEST_CELL = 1.0 / 1024
#: PCG32 round of the calibration rays (the exposure sampler uses 0-3).
RAY_ROUND = 4
#: Rays traced per batch.
BATCH_RAYS = 1 << 22


class Calibration:
    """The rays of every leaf of ``h`` (cast once, by ``sampler``, an
    :class:`hradio.exposure.Exposure`) and the regions; :meth:`measure` sets the correction
    that :meth:`apply` adds to the links' light in the sweeps."""

    def __init__(self, h: Hierarchy, sampler, *, n_rays: int = DEFAULT_RAYS):
        side = int(round(np.sqrt(n_rays)))
        if n_rays < 4 or side * side != n_rays:
            raise ValueError(f"calibration needs a square number of rays per leaf, at least 4 (two halves of "
                             f"two: 4, 9, 16, ...), got {n_rays!r}")
        self.n_rays = int(n_rays)
        self.leaves = np.flatnonzero(h.tree.first_child < 0)
        self.n_nodes = h.tree.n_nodes
        self.hit, self.weight = self._cast(h, sampler)
        #: (n_leaves,) region of every leaf, and (n_regions,) 1.0 where a region holds
        #: MIN_REGION_RAYS rays (0.0: too few rays even for the whole scene; never calibrated)
        self.region, self.full = self._regions(h)
        self.n_regions = len(self.full)
        #: (element, cluster) closed irradiance (n_leaves, 3) of the leaves from the emission
        #: alone (:meth:`set_emitted`)
        self.emitted = None
        #: (n_leaves, 3) ratios of the emitted and the reflected light (1: none measured yet)
        self.ratio_emitted = np.ones((len(self.leaves), 3))
        self.ratio_reflected = np.ones((len(self.leaves), 3))
        #: (n_leaves, 3) irradiance [W/m^2] :meth:`apply` adds to the links' (0: none measured yet)
        self.correction = np.zeros((len(self.leaves), 3))
        self.stats = {}

    def _cast(self, h: Hierarchy, sampler):
        """(n_leaves, n_rays) int32 hit leaf (-1: nothing) and float32 weight of every ray."""
        leaves, m = self.leaves, self.n_rays
        table = np.full((h.scene.n_triangles, 2), -1, dtype=np.int64)
        table[h.patches.triangle, h.patches.side] = np.arange(h.patches.n_patches)
        hit = np.full((len(leaves), m), -1, dtype=np.int32)
        weight = np.zeros((len(leaves), m), dtype=np.float32)
        per = max(1, BATCH_RAYS // m)
        for s in range(0, len(leaves), per):
            ids = leaves[s:s + per]
            prim, back, b1, b2, w = sampler.patch_hits(h.nodes.vertices[ids], h.nodes.normals[ids], ids, m, RAY_ROUND)
            patch = np.where(w > 0, table[prim, back.astype(np.int64)], -1)
            ok = patch >= 0
            node = np.full(len(patch), -1, dtype=np.int64)
            node[ok] = locate(h.tree, patch[ok], b1[ok], b2[ok])
            hit[s:s + len(ids)] = node.reshape(len(ids), m)
            weight[s:s + len(ids)] = np.where(ok, w, 0.0).reshape(len(ids), m)
        return hit, weight

    def _regions(self, h: Hierarchy) -> np.ndarray:
        """(n_leaves,) region of every leaf: grid cells by normal axis and sign, each cell as
        fine as holds MIN_REGION_RAYS rays (module docstring)."""
        leaves = self.leaves
        centre = h.nodes.vertices[leaves].mean(axis=1)
        normal = h.nodes.normals[leaves]
        axis = np.abs(normal).argmax(axis=1)
        bucket = 2 * axis + (normal[np.arange(len(leaves)), axis] > 0)
        lo = centre.min(axis=0) if len(leaves) else np.zeros(3)
        diagonal = float(np.linalg.norm(centre.max(axis=0) - lo)) if len(leaves) else 0.0
        cell = max(diagonal * FINEST_CELL, 1e-9)
        region = np.full(len(leaves), -1, dtype=np.int64)
        todo = np.arange(len(leaves))
        n_regions = 0
        full_parts = []
        while todo.size:
            c = np.floor((centre[todo] - lo) / cell).astype(np.int64)
            last = cell >= diagonal  # one cell holds everything: the rest is one region per bucket
            if last:
                c[:] = 0
            key = ((c[:, 0] * 2097152 + c[:, 1]) * 2097152 + c[:, 2]) * 6 + bucket[todo]
            unique, inverse = np.unique(key, return_inverse=True)
            full = np.bincount(inverse, minlength=len(unique)) * self.n_rays >= MIN_REGION_RAYS
            done = (full | last)[inverse]
            taken, renumber = np.unique(inverse[done], return_inverse=True)
            region[todo[done]] = n_regions + renumber
            n_regions += len(taken)
            full_parts.append(full[taken].astype(np.float64))
            todo = todo[~done]
            cell *= 2.0
        full = np.concatenate(full_parts) if full_parts else np.zeros(0)
        return self._adopt(region, full, centre, bucket, h.nodes.areas[leaves])

    @staticmethod
    def _adopt(region, full, centre, bucket, areas):
        """``region``, ``full`` with the leaves of every region too small for an estimate (left
        over when the grid's cells grew past them) given to the nearest full region of their
        normal's bucket, by area-weighted centre; those with none stay alone, uncalibrated."""
        small = np.flatnonzero(full[region] == 0)
        if small.size == 0 or not full.any():
            return region, full
        k = len(full)
        w = np.bincount(region, weights=areas, minlength=k)
        mid = np.stack([np.bincount(region, weights=areas * centre[:, j], minlength=k) for j in range(3)], 1)
        mid /= np.where(w > 0, w, 1.0)[:, None]
        region_bucket = np.zeros(k, dtype=np.int64)
        region_bucket[region] = bucket
        region = region.copy()
        for b in np.unique(bucket[small]):
            targets = np.flatnonzero((full > 0) & (region_bucket == b))
            if targets.size == 0:
                continue
            mine = small[bucket[small] == b]
            for s in range(0, mine.size, 4096):  # distances to every full region of the bucket
                part = mine[s:s + 4096]
                d = ((centre[part, None, :] - mid[None, targets, :]) ** 2).sum(axis=2)
                region[part] = targets[d.argmin(axis=1)]
        used, region = np.unique(region, return_inverse=True)
        return region, full[used]

    def read(self, Bx: np.ndarray):
        """What every leaf's rays read in the node values ``Bx`` (n_nodes, 3) [W/m^2] at their
        hits: for its even and its odd rays, two independent halves (:meth:`_ratio`), the
        (mean, variance of the mean, sum of squared contributions / n^2) (n_leaves, 3) each."""
        m = self.n_rays
        out = [tuple(np.zeros((len(self.leaves), 3)) for _ in range(3)) for _ in range(2)]
        per = max(1, (1 << 20) // m)
        for s in range(0, len(self.leaves), per):
            hit, w = self.hit[s:s + per], self.weight[s:s + per]
            v = Bx.take(np.maximum(hit, 0), axis=0) * w[..., None]  # weight 0 where nothing is hit
            for half, (mean, var, square) in enumerate(out):
                part = v[:, half::2]
                mean[s:s + per] = part.mean(axis=1)
                square[s:s + per] = (part * part).sum(axis=1) / part.shape[1] ** 2
                var[s:s + per] = part.var(axis=1, ddof=1) / part.shape[1]  # n_rays >= 4: two or more a half
        return out

    def set_emitted(self, element: np.ndarray, cluster: np.ndarray) -> None:
        """The leaves' closed element and cluster irradiance (n_leaves, 3) each from the
        emission alone (without the lights' direct irradiance): :meth:`measure` corrects the
        cluster part by r_E, and the rest of the leaves' link light, the reflected, by r_R."""
        self.emitted = (np.asarray(element, dtype=np.float64), np.asarray(cluster, dtype=np.float64))

    def apply(self, element: np.ndarray, cluster: np.ndarray) -> np.ndarray:
        """The calibrated irradiance of the leaves from the links' closed ``element`` and
        ``cluster`` parts (n_leaves, 3): their sum plus the correction :meth:`measure` set."""
        # never below 0: a cluster link's second-order receiver expansion may gather a little
        # less than nothing at a leaf, and the correction was measured on the last solution
        return np.maximum(element + cluster + self.correction, 0.0)

    def _ratio(self, reading, delivered, scaled, A):
        """Per leaf (n_leaves, 3): the scale of its irradiance part ``scaled`` that gives its
        region the significant part of the difference between what the rays found (``reading``,
        :meth:`read`'s two halves) and what the links ``delivered`` (area means per leaf):
        1 + (t_a (N_b - D) + t_b (N_a - D)) / (2 S), N, D and S the area sums over the region
        (N_a, N_b over each half of the rays), t_a = 1 where half a differs from D by more than Z
        of its standard errors, else 0; bounded to [MIN_RATIO, MAX_RATIO]. Each half decides
        for the other's estimate, so that the decision is independent of the estimate it keeps
        (cross-fitting): a test and an estimate from the same rays keep the differences that came
        out large by chance, a bias where a few bright hits carry the estimate (a slit, a small
        light)."""
        k = self.n_regions
        out = np.ones((k, 3))
        sums = lambda x: np.bincount(self.region, weights=x, minlength=k)
        for c in range(3):
            D = sums(A * delivered[:, c])
            S = sums(A * scaled[:, c])
            N, test = [], []
            for mean, var, square in reading:
                n = sums(A * mean[:, c])
                se = np.sqrt(sums(A * A * var[:, c]))
                z = np.where(se > 0, np.abs(n - D) / np.where(se > 0, se, 1.0), np.where(n != D, np.inf, 0.0))
                q = sums(A * A * square[:, c])  # the sum of the rays' squared contributions
                # by the larger of the two sums: where the links predict more than the rays
                # found, how many such rays that prediction needs
                effective = np.where(q > 0, np.maximum(n, D) * n / np.where(q > 0, q, 1.0), 0.0)
                N.append(n)
                test.append((z > Z) * (effective >= MIN_EFFECTIVE_RAYS) * self.full)
            change = 0.5 * (test[0] * (N[1] - D) + test[1] * (N[0] - D))
            ok = S > 0
            out[:, c] = np.where(ok, np.clip(1.0 + change / np.where(ok, S, 1.0), MIN_RATIO, MAX_RATIO), 1.0)
        return out[self.region]

    def measure(self, h: Hierarchy, element: np.ndarray, cluster: np.ndarray) -> dict:
        """Measure both ratios from the solution in ``h`` (its ``Bx``) and the leaves' closed
        element and cluster irradiance (n_leaves, 3) from it; returns the figures for the stats."""
        E = np.zeros((self.n_nodes, 3))
        E[self.leaves] = h.nodes.emission[self.leaves]
        R = np.where((h.tree.first_child < 0)[:, None], h.Bx - E, 0.0)
        A = h.nodes.areas[self.leaves]
        He_E, Hc_E = self.emitted
        reading_E, reading_R = self.read(E), self.read(R)
        found_E = 0.5 * (reading_E[0][0] + reading_E[1][0])
        found_R = 0.5 * (reading_R[0][0] + reading_R[1][0])
        delivered_E = He_E + Hc_E
        delivered_R = element + cluster - delivered_E
        if EMITTED:
            self.ratio_emitted = self._ratio(reading_E, delivered_E, Hc_E, A)
        self.ratio_reflected = self._ratio(reading_R, delivered_R, delivered_R, A)
        previous = self.correction
        self.correction = (self.ratio_emitted - 1.0) * Hc_E + (self.ratio_reflected - 1.0) * delivered_R
        change = float(np.abs(A[:, None] * (self.correction - previous)).sum())
        Aw = A / A.sum() if A.sum() > 0 else A

        def mean(x):
            return float((Aw * x[:, 1]).sum())

        self.stats = {"calibration_rays": int(self.hit.size), "calibration_regions": self.n_regions,
                      "calibration_emitted": mean(found_E) / max(mean(delivered_E), 1e-300),
                      "calibration_reflected": mean(found_R) / max(mean(delivered_R), 1e-300),
                      "mean_ratio_emitted": mean(self.ratio_emitted),
                      "mean_ratio_reflected": mean(self.ratio_reflected),
                      "calibration_change": change,
                      "mean_correction": mean(self.correction)}
        return self.stats
