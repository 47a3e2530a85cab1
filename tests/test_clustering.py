"""Clustering (Smits et al. 1994, Sillion 1995): one initial link, agreement with the unclustered
hierarchy, conservation in a furnace filled with objects, and the link budget."""

from __future__ import annotations

import numpy as np
import pytest

import hradio
from hradio.clusters import build_clusters
from hradio.mesh import make_elements, patches_of

from builders import SCENES, array_scene, box_quads, quad_triangles


def _shape_means(sol):
    A = sol.element_areas
    out = []
    for k in range(len(sol.shape_names)):
        m = sol.element_shape == k
        out.append(sol.radiosity[m].T @ A[m] / A[m].sum())
    return np.array(out)


def test_cluster_tree_partitions_the_patches():
    """Every patch is the child of exactly one leaf cluster; the root holds the total area."""
    scene = hradio.load_scene(SCENES / "cornell-box.xml")
    p = patches_of(scene)
    el = make_elements(scene, p, np.arange(p.n_patches), np.zeros(p.n_patches, int), np.zeros((p.n_patches, 3), int))
    ct = build_clusters(el.vertices, el.areas, el.normals, leaf_size=2)
    kids = ct.child_ids[ct.child_ids >= 0]
    assert np.array_equal(np.sort(kids), np.arange(p.n_patches))
    assert ct.area[0] == pytest.approx(el.areas.sum(), rel=1e-12)
    assert (ct.radius[1:] <= ct.radius[ct.parent[1:]] + 1e-9).all()  # children inside parents


def test_clustering_on_and_off_agree():
    """Cornell box: the converged shape averages with and without clustering agree within 1%
    (measured 0.3%); with clustering the solve starts from exactly one link, root <- root."""
    scene = hradio.load_scene(SCENES / "cornell-box.xml")
    off = hradio.solve(scene, eps=2e-5, clustering=False)
    on = hradio.solve(scene, eps=2e-5, clustering=True)
    assert on.stats["n_initial_links"] == 1 and on.stats["clustering"]
    assert off.stats["n_initial_links"] > 100
    a, b = _shape_means(off), _shape_means(on)
    np.testing.assert_allclose(b, a, rtol=1e-2)


def _furnace_with_objects():
    """Closed 4 x 4 x 4 box (inward) holding a 4 x 4 grid of 0.5-cubes (outward faces); every
    surface has E = 1 and rho = 0.5: in a closed enclosure the exact answer is B = E/(1-rho) = 2."""
    tris = [t for q in box_quads((4.0, 4.0, 4.0)).values() for t in quad_triangles(q)]
    cube = box_quads((0.5, 0.5, 0.5))
    for i in range(4):
        for j in range(4):
            off = np.array([0.5 + i, 1.0 + 0.5 * ((i + j) % 3), 0.5 + j])
            for q in cube.values():
                q = (q + off)[::-1]  # outward
                tris += quad_triangles(q)
    return array_scene(tris, 0.5, 1.0)


def test_cluster_transfers_create_no_energy():
    """In the closed furnace filled with objects, the irradiance all elements receive,
    sum H A with H = (B - E) / rho, cannot exceed the radiosity all of them send out, sum B A:
    light is only redistributed (per channel). The area-weighted B stays within 5% of 2."""
    scene = _furnace_with_objects()
    sol = hradio.solve(scene, eps=1e-3, clustering=True)
    assert sol.stats["n_cluster_links"] > 0
    A = sol.element_areas[:, None]
    B = sol.radiosity
    H = (B - sol.element_emission) / sol.element_reflectance
    received = (H * A).sum(axis=0)
    sent = (B * A).sum(axis=0)
    assert (received <= sent).all(), (received, sent)
    mean_B = (B * A).sum(axis=0) / A.sum()
    np.testing.assert_allclose(mean_B, 2.0, rtol=5e-2)


def test_closure_brings_the_clustered_furnace_closer():
    """Closure (hradio.solvers.hierarchical, closure=True): every leaf of the closed furnace filled
    with objects is enclosed, so its cluster links are scaled to gather what its element links
    leave of a uniform environment, sum_s F_ls = 1: the far-field cluster model's errors no
    longer reach the radiosity (B = E / (1 - rho) = 2 exactly); what remains is the element
    links' own closure error (8 shadow rays a link), which closure leaves alone. Measured at
    eps 1e-3, left out the cube faces flush with the walls (coplanar contact, nothing to
    gather: B = 1): median element error 0.44% with closure (0.40% with the receivers' closure
    alone, before the source scale), 0.72% without; area mean 1.42% (1.38%) and 1.74% (the
    final gather's own shadow rays on partly visible links halved the error without closure:
    it was 1.21%, 0.62% with closure). Limits: 0.85 and 0.9 times the figure without, and a median below 0.55%
    with closure."""
    scene = _furnace_with_objects()
    errors = {}
    for closure in (False, True):
        sol = hradio.solve(scene, eps=1e-3, clustering=True, closure=closure)
        e = np.abs(sol.radiosity / 2.0 - 1.0).max(axis=1)
        A = sol.element_areas
        free = e < 0.4  # the contact faces gather nothing (B = E = 1, error 0.5)
        assert free.mean() > 0.9
        errors[closure] = (float(np.median(e[free])), float((e * A)[free].sum() / A[free].sum()))
    assert sol.stats["n_closure_raised"] > 0 and sol.stats["n_closure_capped"] > 0
    assert sol.stats["enclosed_area"] > 0.95
    assert errors[True][0] < 0.85 * errors[False][0], errors
    assert errors[True][0] < 5.5e-3, errors
    assert errors[True][1] < 0.9 * errors[False][1], errors


def _furnace_with_a_window(reflectance):
    """The furnace filled with objects (above) with a 2 x 2 m window in its wall x = 0 (the walls
    as 1 m quads, four of them left out): E = 1 on every surface, light escapes through the
    window, so most leaves see the void through a small part of their hemisphere."""
    tris = []
    for q in box_quads((4.0, 4.0, 4.0)).values():
        q = np.asarray(q, dtype=float)
        u, v = (q[1] - q[0]) / 4, (q[3] - q[0]) / 4
        for i in range(4):
            for j in range(4):
                p0 = q[0] + u * i + v * j
                c = p0 + 0.5 * (u + v)
                if abs(c[0]) < 1e-9 and 1 < c[1] < 3 and 1 < c[2] < 3:
                    continue
                tris += quad_triangles(np.array([p0, p0 + u, p0 + u + v, p0 + v]))
    cube = box_quads((0.5, 0.5, 0.5))
    for i in range(4):
        for j in range(4):
            off = np.array([0.5 + i, 1.0 + 0.5 * ((i + j) % 3), 0.5 + j])
            for q in cube.values():
                tris += quad_triangles((np.asarray(q) + off)[::-1])
    return array_scene(tris, reflectance, 1.0)


def test_closure_corrects_the_leaves_that_see_an_opening():
    """Closure scales each leaf's cluster irradiance to its enclosed fraction q measured by rays
    (hradio.hierarchy.closure.set_closure), also where q < 1: a leaf that sees the window used to
    keep its cluster links' far-field loss (target min(G, 1)), and in a room lit through a window
    nearly every leaf sees it, so every bounce lost that share. The furnace with a window,
    reflectance 0.8, clustered with a link
    budget of 3000 (most cluster links stay unopened, as in the bathroom's budget-limited solve):
    the area-mean radiosity must be the converged one, 4.300 (the dense solver at max_edge 0.5
    and 0.3: 4.3003 and 4.3006, 3,712 and 14,848 elements, measured). Measured 4.1635 (-3.2%,
    556 leaves; the dense solver at one element per triangle gives 4.175, -2.9%); it was 3.627
    (-15.7%) before. Limit 5%."""
    scene = _furnace_with_a_window(0.8)
    sol = hradio.solve(scene, eps=1e-3, clustering=True, link_budget=3000)
    assert sol.status == "budget" and sol.stats["n_cluster_links"] > 0
    assert sol.stats["enclosed_area"] < 0.5  # most leaves see the window
    A = sol.element_areas
    mean_B = float((A * sol.radiosity[:, 0]).sum() / A.sum())
    assert mean_B == pytest.approx(4.300, rel=0.05), mean_B


def test_link_budget_gives_a_coarser_complete_solution():
    scene = _furnace_with_objects()
    full = hradio.solve(scene, eps=1e-3, clustering=True)
    small = hradio.solve(scene, eps=1e-3, clustering=True, link_budget=2000)
    assert small.status == "budget" and "budget" in small.message
    assert small.stats["n_links"] < full.stats["n_links"]
    assert small.n_elements <= full.n_elements
    assert np.isfinite(small.radiosity).all() and (small.radiosity > 0).all()


def _generated_room(tmp_path, triangles=1000):
    import importlib.util
    import sys
    import warnings

    path = SCENES / "generate.py"
    spec = importlib.util.spec_from_file_location("hradio_scenes_generate", path)
    generate = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = generate
    spec.loader.exec_module(generate)
    info = generate.generate_room(triangles, seed=0, path=tmp_path / "room")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return hradio.load_scene(info.xml)


def _patch_luminance(sol):
    Y = sol.radiosity @ np.array([0.2126, 0.7152, 0.0722])
    pid, A = sol.elements.patch, sol.element_areas
    k = int(pid.max()) + 1
    w = np.bincount(pid, A, k)
    return np.bincount(pid, A * Y, k) / w, w


def _box_with_a_fine_cube(n=12):
    """Closed 1 m box (inward faces, rho 0.5) lit by its ceiling (E = 1), holding a 0.1 m cube
    (outward, rho 0.8) whose faces are n x n grids of quads: 12 n^2 small triangles."""
    tris = [t for q in box_quads((1.0, 1.0, 1.0)).values() for t in quad_triangles(q)]
    emission = [np.ones(3) if np.allclose([c[1] for c in t], 1.0) else np.zeros(3) for t in tris]
    reflectance = [np.full(3, 0.5)] * len(tris)
    lo = np.array([0.45, 0.0, 0.45])
    for q in box_quads((0.1, 0.1, 0.1)).values():
        q = q[::-1] + lo  # outward
        u, v = q[1] - q[0], q[3] - q[0]
        for i in range(n):
            for j in range(n):
                p0 = q[0] + u * i / n + v * j / n
                tris += quad_triangles(np.array([p0, p0 + u / n, p0 + u / n + v / n, p0 + v / n]))
                emission += [np.zeros(3)] * 2
                reflectance += [np.full(3, 0.8)] * 2
    return array_scene(tris, np.array(reflectance), np.array(emission))


def test_negligible_near_field_loses_at_most_its_bound(monkeypatch):
    """A non-admissible cluster link between two ends no larger than the minimum element area,
    whose receiver could take at most eps * P from its source, is left unopened and carries
    nothing (hradio.clusters, NEGLIGIBLE_SHARE / NEGLIGIBLE_AREA): it can only lose
    light, never create it, and saves the links of a finely tessellated object's own near field.
    Box with a 1,728-triangle cube, min_area 1e-3 m^2 (the cube's leaf clusters are smaller):
    2,739 links dropped, 40k links in all instead of 62k; absorbed / emitted changes by 0.07% and
    the cube's mean luminance by 0.09% (measured); limits 0.5% and 1%. With NEGLIGIBLE_SHARE = 0
    none is dropped."""
    from hradio.clusters import refinement as clustering
    scene = _box_with_a_fine_cube()
    kw = dict(eps=1e-3, clustering=True, min_area=1e-3, final_gather=False)
    monkeypatch.setattr(clustering, "NEGLIGIBLE_SHARE", 1.0)  # the default
    with_drop = hradio.solve(scene, **kw)
    monkeypatch.setattr(clustering, "NEGLIGIBLE_SHARE", 0.0)
    without = hradio.solve(scene, **kw)
    assert with_drop.stats["n_negligible_links"] > 100
    assert without.stats["n_negligible_links"] == 0
    assert with_drop.stats["n_links"] < without.stats["n_links"]
    a, b = with_drop.power(), without.power()
    # dropping links loses light, up to the noise of the cluster links' visibility (8 random
    # point pairs a link; the two solves draw them differently once their links differ): absorbed
    # / emitted without the drop spans 0.9988-1.0014 over seeds 0-2 (measured), hence 0.3%
    assert (a["absorbed"] <= b["absorbed"] * (1 + 0.003)).all(), (a["absorbed"], b["absorbed"])
    ratio_a, ratio_b = a["absorbed"] / a["emitted"], b["absorbed"] / b["emitted"]
    assert np.abs(ratio_a - ratio_b).max() < 0.005, (ratio_a, ratio_b)
    ya, w = _patch_luminance(with_drop)
    yb, _ = _patch_luminance(without)
    cube = np.arange(len(ya)) >= 12
    mean_a = (w * ya)[cube].sum() / w[cube].sum()
    mean_b = (w * yb)[cube].sum() / w[cube].sum()
    assert abs(mean_a / mean_b - 1) < 0.01, (mean_a, mean_b)


def test_clustered_transfer_keeps_the_energy_of_a_closed_room(tmp_path):
    """A generated closed room (scenes/generate.py, 1980 triangles, seed 0): every watt the
    lights emit is absorbed somewhere, absorbed / emitted = 1. At eps 1e-3 most of its light
    travels over cluster links, whose far-field model (hradio.clusters.transfer) neither gathers
    nor sends the right sums of form factors; the closure makes each leaf's gathering sum right
    and the source scale its sending sum (hradio.hierarchy.closure). Measured 0.9978-0.9982 by
    channel (0.9994-0.9998 without the scale's floor MIN_SOURCE_SCALE); with the receivers'
    closure alone 0.9732-0.9756 (too dark by 2.5%). Limits 0.99 and 1.01."""
    scene = _generated_room(tmp_path, triangles=2000)
    sol = hradio.solve(scene, eps=1e-3, clustering=True)
    assert sol.stats["n_cluster_links"] > 1000
    p = sol.power()
    ratio = p["absorbed"] / p["emitted"]
    assert ((ratio >= 0.99) & (ratio <= 1.01)).all(), ratio


def _subdivided_box(n):
    """Closed 1 m box (inward faces, rho 0.5), each face an n x n grid of quads (12 n^2
    triangles), lit by its ceiling (E = 1)."""
    tris = []
    for q in box_quads((1.0, 1.0, 1.0)).values():
        u, v = q[1] - q[0], q[3] - q[0]
        for i in range(n):
            for j in range(n):
                p0 = q[0] + u * i / n + v * j / n
                tris += quad_triangles(np.array([p0, p0 + u / n, p0 + u / n + v / n, p0 + v / n]))
    emission = [np.ones(3) if np.allclose([c[1] for c in t], 1.0) else np.zeros(3) for t in tris]
    return array_scene(tris, 0.5, np.array(emission))


def _closure_of_a_clustered_box(monkeypatch, rounds):
    """Solve the 192-triangle box clustered at eps 1e-2 (most light on cluster links) with
    ``rounds`` source-scaling rounds. Returns per leaf its outgoing sum of form factors over all
    links (element and cluster, each receiver scaled by its closure, the cluster links' by the
    source scale) and its gathering sum G, both from the last closure."""
    import hradio.hierarchy.closure as closure
    import hradio.hierarchy.sweep as sweep
    from hradio.hierarchy.gather import irradiance, outgoing

    seen = {}

    def spy(h, links, H_element, cluster=None):
        out = closure.close(h, links, H_element, cluster)
        seen.update(h=h, links=links, H_element=H_element, cluster=cluster)
        return out

    monkeypatch.setattr(closure, "SOURCE_ROUNDS", rounds)
    monkeypatch.setattr(sweep, "close", spy)
    sol = hradio.solve(_subdivided_box(4), eps=1e-2, clustering=True)
    assert sol.stats["n_cluster_links"] > 1000
    h, links, cluster = seen["h"], seen["links"], seen["cluster"]
    leaf = h.tree.first_child < 0
    ce, cc, scale = h.closure[:, leaf]
    A, e = h.nodes.areas[leaf], h.exposure[leaf]
    O_e = outgoing(h, links, np.where(leaf, h.closure[0] * h.nodes.areas, 0.0))[leaf] / (A * e)
    O_c = cluster.outgoing(np.where(leaf, h.closure[1] * h.nodes.areas, 0.0))[leaf]
    G = (ce * seen["H_element"][leaf, 0] + cc * cluster.irradiance(h.closure[2])[leaf, 0]) / e
    return O_e + scale * O_c, G, seen


def test_source_scale_makes_every_leaf_send_all_it_emits(monkeypatch):
    """In a closed box every leaf sends all of its light to the other surfaces: its outgoing
    sum of form factors sum_r A_r F_rs / A_s is 1 (Cohen & Wallace 1993, ch. 2, by reciprocity
    from sum_r F_sr = 1). The receivers' closure alone leaves the sums of the 192-triangle box's
    leaves (clustered, eps 1e-2) between 0.930 and 1.058 (measured); with the source scale
    (hradio.hierarchy.closure.close) they are 1 to 4e-7 (measured; 1e-4 after one round), and the
    gathering sums G stay 1 (the furnace B = E / (1 - rho)). Limits 1e-3, and a spread above 0.05 without it."""
    sent, G, _ = _closure_of_a_clustered_box(monkeypatch, rounds=0)
    assert np.abs(sent - 1.0).max() > 0.05, sent
    np.testing.assert_allclose(G, 1.0, atol=1e-3)
    sent, G, _ = _closure_of_a_clustered_box(monkeypatch, rounds=2)
    np.testing.assert_allclose(sent, 1.0, atol=1e-3)
    np.testing.assert_allclose(G, 1.0, atol=1e-3)


def test_outgoing_sums_are_the_transposed_gathers(monkeypatch):
    """The outgoing sums come from the transposes of the gathers: for any receiver weights w
    and leaf radiosity x, sum_r w_r H_r(x) = sum_s x_s out_s(w) (an identity of linear maps, to
    rounding) for the element links' gather with its push and pull
    (hradio.hierarchy.gather.outgoing), and for the cluster links' (ClusterProbe.outgoing, per
    watt sent) with x each leaf's power in the probe's uniform state, where the far-field
    model shares a cluster's intensity among its leaves. Measured equal to 2e-16 relative in
    this box; limits 1e-12 and 1e-9."""
    from hradio.hierarchy.gather import irradiance, outgoing
    from hradio.hierarchy.pushpull import pull

    _, _, seen = _closure_of_a_clustered_box(monkeypatch, rounds=2)
    h, links, cluster = seen["h"], seen["links"], seen["cluster"]
    leaf = h.tree.first_child < 0
    rng = np.random.default_rng(3)
    w = np.where(leaf, rng.random(h.tree.n_nodes), 0.0)
    x = np.where(leaf, rng.random(h.tree.n_nodes), 0.0)
    B, Bx = pull(h, (x * h.exposure)[:, None].repeat(3, axis=1), x[:, None].repeat(3, axis=1), spread=False)
    forward = (w * irradiance(h, links, Bx)[:, 0])[leaf].sum()
    np.testing.assert_allclose((outgoing(h, links, w) * x)[leaf].sum(), forward, rtol=1e-12)
    power = (h.nodes.areas * h.exposure)[leaf]  # each leaf's power in the uniform state
    forward = (w * cluster.irradiance(np.ones(h.tree.n_nodes))[:, 0])[leaf].sum()
    np.testing.assert_allclose((cluster.outgoing(w)[leaf] * power).sum(), forward, rtol=1e-9)


def test_cluster_links_carry_no_light_through_a_solid_wall():
    """Two closed boxes 10 cm apart, the light in box A (tests/two_rooms.py sealed_rooms, 386
    triangles, clustered): box B is sealed off, so its radiosity is exactly 0. Cluster links
    between the boxes whose sampled point pairs never faced each other used to get visibility
    1, and their far-field transfer (which does not vanish there) lit box B with 3.5e-5 W/m^2
    at eps 1e-3 (2e-4 of box A's 0.150, measured); their rays are now traced, and all blocked."""
    from builders import shape_means
    from two_rooms import sealed_rooms

    sol = hradio.solve(sealed_rooms(), clustering=True, eps=1e-3)
    assert sol.stats["n_cluster_links"] > 1000
    means = shape_means(sol)
    assert means["shape_1"] == 0.0, means
    assert means["shape_0"] > 0.1, means


def test_clustered_closed_room_keeps_its_energy_at_the_defaults(tmp_path):
    """Issue 16's energy target: a closed generated room (scenes/generate.py, 500 triangles,
    clustering forced on) absorbs what its lights emit, absorbed / emitted >= 0.99, at the
    solver's defaults. Measured 0.9961-0.9970 by channel (500 triangles), 0.9959 (1k), 0.9983
    (4k) with the receivers' closure alone, which overshot to 1.016-1.019 at 16k; with the
    source scale 1.002-1.005 at 16k (benchmarks/RESULTS.md, "energy"). Limits 0.99 and 1.01
    (exact: 1, every watt is absorbed somewhere in a closed room)."""
    scene = _generated_room(tmp_path, triangles=500)
    sol = hradio.solve(scene, clustering=True)
    assert sol.stats["n_cluster_links"] > 1000
    p = sol.power()
    ratio = p["absorbed"] / p["emitted"]
    assert ((ratio >= 0.99) & (ratio <= 1.01)).all(), ratio


def test_clustered_light_through_a_slit_matches_the_dense_oracle():
    """Two unit rooms joined by a 5 cm slit in a thin wall, every face split 5 x 5 (tests/two_rooms.py,
    700 triangles, 650 patches: clustered), the light in room A: room B's mean radiosity against
    the dense oracle on the same mesh, 0.004783 W/m^2 (one element per triangle, 4 rays per
    pair; measured). The wall's two sides share octree clusters with the floors and walls of
    either room beside it; a cluster link's visibility was drawn from points spread over such a
    cluster by area, so the bright room-A patches of a source cluster took the visibility of its
    dim room-B ones and shone through the wall: room B came out 1.29x too bright (measured).
    With the source points drawn by power (hradio.clusters.links) it is 0.993 (measured; 1.08
    with the cluster links' transport rays drawn afresh each round, benchmarks/RESULTS.md
    "doorgap2"); 10 %
    leaves room for the far field's other approximations (its receivers still share one
    visibility per link), far below the leak."""
    from builders import shape_means
    from two_rooms import two_rooms

    dense_room_b = 0.004783
    # the links' own transport: calibration (hradio.hierarchy.calibration) would read room B's
    # light with rays afterwards, and few of them pass the slit
    sol = hradio.solve(two_rooms(gap=0.05, cells=5), clustering=True, calibration=0)
    assert sol.stats["n_cluster_links"] > 10_000
    room_b = shape_means(sol)["shape_1"]
    assert abs(room_b / dense_room_b - 1) < 0.10, room_b


def _facing_squares(gap, n=8):
    """Two unit squares face to face ``gap`` apart, each an n x n grid of quads: the lower one
    (y = 0, facing +y) emits E = 1 and is black, the upper one (y = gap, facing -y) reflects 0.5."""
    tris = []
    for i in range(n):
        for j in range(n):
            x0, x1, z0, z1 = i / n, (i + 1) / n, j / n, (j + 1) / n
            tris += quad_triangles(np.array([(x0, 0, z0), (x0, 0, z1), (x1, 0, z1), (x1, 0, z0)]))
    low = len(tris)
    tris += [t[:, :] + np.array([0.0, gap, 0.0]) for t in
             [t[[0, 2, 1]] for t in np.asarray(tris, dtype=float)]]  # the same grid, wound facing -y
    refl = np.zeros((len(tris), 3))
    refl[low:] = 0.5
    emis = np.zeros((len(tris), 3))
    emis[:low] = 1.0
    return array_scene(tris, refl, emis)


def _parallel_squares_form_factor(x, y):
    """F between directly opposed parallel rectangles of sides x, y at unit distance (Howell's
    catalogue, C-11; Cohen & Wallace 1993, table 4.1)."""
    import math

    a, b = 1 + x * x, 1 + y * y
    return 2 / (math.pi * x * y) * (math.log(math.sqrt(a * b / (a + b - 1))) + x * math.sqrt(b) * math.atan(x / math.sqrt(b))
                                    + y * math.sqrt(a) * math.atan(y / math.sqrt(a)) - x * math.atan(x) - y * math.atan(y))


@pytest.mark.parametrize("seed", [0, 1])
def test_near_cluster_links_carry_the_form_factor(seed):
    """A cluster link the link budget leaves unopened between near ends (centres closer than
    ADMISSIBILITY (r_R + r_S)) carries the pairs' sampled mean kernel, not the far field's
    kernel at the centres (hradio.clusters.links, the kernel factor). Two unit squares 0.5 m
    apart, face to face, clustered with a link budget of 70 (64 cluster links between the
    octree's children, no element link) and no closure (which would hide the transport's error
    behind its raise): the upper square's mean irradiance is the form factor F = 0.41525 (closed
    form, Howell C-11 with x = y = 2). Measured 0.354 (-15%) with the far field at the centres
    alone; 0.419-0.429 with the kernel factor (seeds 0-2, 8 rays a link). Limit 5%."""
    expected = _parallel_squares_form_factor(2.0, 2.0)
    assert expected == pytest.approx(0.41525, abs=1e-5)
    sol = hradio.solve(_facing_squares(0.5), clustering=True, closure=False, link_budget=70, seed=seed)
    assert sol.status == "budget" and sol.stats["n_element_links"] == 0 and sol.stats["n_cluster_links"] > 0
    upper = sol.elements.normals[:, 1] < -0.5
    A = sol.element_areas[upper]
    H = float((A * sol.radiosity[upper, 0]).sum() / A.sum()) / 0.5
    assert H == pytest.approx(expected, rel=0.05), H


def _big_emitter_over_a_small_square(height=0.25, side=0.25, n=8):
    """A 1 x 1 m emitter made of two triangles (y = 0, facing +y, E = 1, black) and, centred
    ``height`` above it, a ``side`` x ``side`` square facing it (-y), an n x n grid of quads of
    reflectance 0.5: one small receiver cluster under an element far larger than it."""
    tris = list(quad_triangles(np.array([(0, 0, 0), (0, 0, 1), (1, 0, 1), (1, 0, 0)], dtype=float)))
    low = len(tris)
    c0 = 0.5 - side / 2
    for i in range(n):
        for j in range(n):
            x0, x1 = c0 + side * i / n, c0 + side * (i + 1) / n
            z0, z1 = c0 + side * j / n, c0 + side * (j + 1) / n
            quad = quad_triangles(np.array([(x0, height, z0), (x0, height, z1), (x1, height, z1), (x1, height, z0)]))
            tris += [t[[0, 2, 1]] for t in quad]
    tris = np.asarray(tris, dtype=float)
    refl = np.zeros((len(tris), 3))
    refl[low:] = 0.5
    emis = np.zeros((len(tris), 3))
    emis[:low] = 1.0
    return array_scene(tris, refl, emis)


def _mean_point_to_square_form_factor(height=0.25, side=0.25, m=200):
    """Mean over the small square of the differential-element form factor to the parallel unit
    square below it: four corner rectangles per point (Howell B-3, element parallel to a
    rectangle over one corner), averaged over m x m points (converged to 1e-6)."""
    def corner(X, Y):
        return (X / np.sqrt(1 + X * X) * np.arctan(Y / np.sqrt(1 + X * X))
                + Y / np.sqrt(1 + Y * Y) * np.arctan(X / np.sqrt(1 + Y * Y))) / (2 * np.pi)

    u = 0.5 - side / 2 + side * (np.arange(m) + 0.5) / m
    x, z = np.meshgrid(u, u)
    return float(sum(corner(a / height, b / height) for a in (x, 1 - x) for b in (z, 1 - z)).mean())


def test_a_large_emitter_is_split_for_the_small_cluster_below_it():
    """A small square (one cluster of 128 triangles) 0.25 m above a 1 x 1 m emitter of two
    triangles, clustered, link budget 300, no closure: its mean irradiance is the mean
    point-to-square form factor, 0.8227 (Howell B-3, averaged in closed form per point). The
    emitter's triangles (bounding radius 0.75 m) are too large for that distance, so no opening
    of the receiver cluster makes their cluster links admissible; the cluster oracle splits the
    emitter instead (SPLIT_ELEMENT_ENDS), and the admissible links carry the triangles' own
    irradiance vector (hradio.clusters.transfer.ELEMENT_SOURCE_FIELD). Measured over seeds 0-3:
    0.967-1.008 of it, mean 0.988; opening the receiver cluster alone, 0.736-0.946, mean 0.838.
    Limit: the mean within 3 %."""
    expected = _mean_point_to_square_form_factor()
    assert expected == pytest.approx(0.82273, abs=1e-4)
    ratios = []
    for seed in range(4):
        sol = hradio.solve(_big_emitter_over_a_small_square(), clustering=True, closure=False, link_budget=300,
                           seed=seed)
        assert sol.status == "budget"
        upper = sol.elements.normals[:, 1] < -0.5
        A = sol.element_areas[upper]
        ratios.append(float((A * sol.radiosity[upper, 0]).sum() / A.sum()) / 0.5 / expected)
    assert abs(np.mean(ratios) - 1.0) < 0.03, ratios


def test_cluster_sums_are_the_running_sums_over_the_rows_bit_for_bit():
    """ClusterTransfer._cluster_sums (a cluster's sum over its patch range) runs one contiguous
    running sum per trailing entry; numpy's running sum over the rows of the (n, 3, 3) moments
    adds the same values in the same order, so the sums are equal bit for bit, for powers
    (n, 3) and moments (n, 3, 3) alike."""
    from hradio.clusters import Clustering

    scene = hradio.load_scene(SCENES / "cornell-box.xml")
    p = patches_of(scene)
    el = make_elements(scene, p, np.arange(p.n_patches), np.zeros(p.n_patches, int), np.zeros((p.n_patches, 3), int))
    ct = build_clusters(el.vertices, el.areas, el.normals, leaf_size=2)
    cl = Clustering(ct, p.n_patches, None, 1, 0)
    rng = np.random.default_rng(4)
    for shape in ((p.n_patches, 3), (p.n_patches, 3, 3)):
        values = rng.lognormal(size=shape)
        running = np.concatenate([np.zeros((1,) + shape[1:]), np.cumsum(values[ct.order], axis=0)])
        assert np.array_equal(cl._cluster_sums(values), running[ct.stop] - running[ct.start])
