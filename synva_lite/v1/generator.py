"""SynVA-V1 as one generator: sampled topologies, TreeFlowNet geometry, meshes, labeled samples.

:class:`V1Generator` holds the topology GPT, TreeFlowNet and the z-normalisation statistics, is
saved and loaded as one checkpoint (plain data, ``weights_only=True``), and turns draws into

- spline trees (:meth:`V1Generator.sample`),
- healthy closed vessels (:meth:`V1Generator.vessels`, through :func:`synva_lite.trees.to_mesh`),
  and vessels ready for P1's sample stages (:meth:`V1Generator.healthy_vessel`: ends fitted for
  opening, branched when the bifurcation strategy asks for it),
- labeled samples with an aneurysm (:meth:`V1Generator.labeled_sample`, and datasets with
  ``dataset.generate(vessel=V1Generator.load(path))``): the vessel goes through P1's ostium
  strategies, the sac (P1's or a learned one), stitching, openings (one per tree end) and labeling,
  as a procedural tree does in ``generate_sample(vessel="tree")``.
"""

from __future__ import annotations

from dataclasses import asdict

import numpy as np

from ..errors import SynVAError, SynVAGenerationError, check_int
from ..trees.reconstruction.mesh import MeshParams
from ..trees.representation.tree import TreeStats, VesselTree
from .flow import CONTACT_GUIDANCE, GUIDANCE_FROM, sample_geometry
from .treeflownet import FlowParams, build_flow_model
from .topology import TopologyParams, build_model, child_counts_from_parent, sample_topologies
from .._rng import as_generator

FORMAT = "synva-v1-1"
#: V1 vessels with more faces than this are redrawn before the sample stages (whose remeshing scales
#: with the smallest radius): an undertrained model can give a few huge rings.
MAX_FACES = 60_000


#: The meshing of :meth:`V1Generator.healthy_vessel`: ``trees.to_mesh``'s defaults without its
#: retries (other remeshings of the union, coarser Poisson depths), with a Poisson octree no finer
#: than a quarter reference radius a cell (``MeshParams.poisson_cell``: depth 5 to 8 on V1's trees)
#: and complete to depth 3 (``poisson_full_depth``). On 40 V1 trees the meshing took 23 % less time
#: (81 s against 106 s on one core), the same trees failed, and the surfaces moved by 0.08 smallest
#: radii at most in the median tree (0.21 in the worst; mean distance 0.008 radii)
FAIL_FAST = MeshParams(retry_union_remesh=(), coarser_poisson=0, poisson_cell=0.25, poisson_full_depth=3)


def _branched(parent) -> bool:
    """Whether a topology (parent array, root first) has a bifurcation: a node of degree 3 or more."""
    deg = child_counts_from_parent(parent) + (np.arange(len(parent)) > 0)
    return bool((deg >= 3).any())


class V1Generator:
    """The topology model, the geometry model and the statistics of one training run.

    Parameters
    ----------
    topology_model : transformers.GPT2LMHeadModel
        The event-grammar GPT (:func:`synva_lite.v1.topology.train_topology`).
    topology_params : TopologyParams
    flow_model : torch.nn.Module
        TreeFlowNet (:func:`synva_lite.v1.flow.train_flow`).
    flow_params : FlowParams
    stats : TreeStats
        The node-vector normalisation of the training trees.
    meta : dict, optional
        Provenance (training data, epochs ...), stored in the checkpoint.
    """

    __name__ = "SynVA-V1"
    # set by load: a dataset records which model drew its vessels
    checkpoint_sha256 = None

    def __init__(self, topology_model, topology_params: TopologyParams, flow_model, flow_params: FlowParams,
                 stats: TreeStats, *, meta: dict | None = None):
        self.topology_model = topology_model
        self.topology_params = topology_params
        self.flow_model = flow_model
        self.flow_params = flow_params
        self.stats = stats
        self.meta = dict(meta or {})

    # ---- drawing ----------------------------------------------------------------------------------
    def sample(self, n: int, rng: int = 0, *, max_events: int = 48, min_nodes: int = 4,
               contact_guidance: float = CONTACT_GUIDANCE) -> list:
        """``n`` spline trees: topologies from the GPT, geometry from TreeFlowNet (seeded by ``rng``,
        which is split into one independent stream per stage).

        Topologies with fewer than ``min_nodes`` nodes are redrawn (a vessel needs a few nodes).

        Parameters
        ----------
        n : int
        rng : int
        max_events : int
            The event budget of the grammar mask.
        min_nodes : int
        contact_guidance : float
            Steer the geometry away from branches that meet (from time ``GUIDANCE_FROM`` on; 0: the
            paper's plain Euler sampler).

        Returns
        -------
        list of VesselTree
        """
        parents, geometry_seed = self._topologies(n, rng, max_events=max_events, min_nodes=min_nodes)
        return self._geometry(parents, geometry_seed, contact_guidance)

    def _topologies(self, n: int, rng: int, *, max_events: int = 48, min_nodes: int = 4):
        """The first stage of :meth:`sample`: ``n`` parent arrays, and the seed of the geometry stage."""
        check_int("n", n, 1)
        # one independent stream per stage: the topologies' draws never share bits with the geometry's
        topology_rng, geometry_rng = as_generator(rng).spawn(2)
        parents: list = []
        k = 0
        while len(parents) < n:
            draws = sample_topologies(self.topology_model, max(n - len(parents), 8),
                                      seed=int(topology_rng.integers(2**31 - 1)), max_events=max_events)
            parents += [p for p in draws if len(p) >= min_nodes][: n - len(parents)]
            k += 1
            if k > 50:
                raise SynVAGenerationError(f"the topology model gives no tree of >= {min_nodes} nodes in 50 tries")
        return parents, int(geometry_rng.integers(2**31 - 1))

    def _geometry(self, parents: list, seed: int, contact_guidance: float = CONTACT_GUIDANCE) -> list:
        """The second stage of :meth:`sample`: TreeFlowNet's trees for the topologies."""
        return sample_geometry(self.flow_model, self.stats, parents, self.flow_params, seed=seed,
                               contact_guidance=contact_guidance, guidance_from=GUIDANCE_FROM)

    def vessels(self, n: int, rng: int = 0, *, max_tries: int = 4, skip_contacts: bool = True,
                report: dict | None = None) -> list:
        """``n`` ``(tree, closed mesh)`` pairs; trees whose reconstruction is not one closed genus-0
        surface are replaced by new draws (up to ``max_tries`` rounds).

        Parameters
        ----------
        n : int
        rng : int
        max_tries : int
        skip_contacts : bool
            Redraw trees whose branches meet away from a junction
            (:func:`synva_lite.trees.branch_contacts`) without meshing them: their union has a handle
            and the meshing, a few seconds per tree, would fail anyway.
        report : dict, optional
            Receives the counts ``drawn``, ``contacts`` (skipped) and ``mesh_failed``.

        Returns
        -------
        list of (VesselTree, trimesh.Trimesh)
        """
        from ..trees.representation.features import branch_contacts
        from ..trees.reconstruction.mesh import to_mesh

        out: list = []
        rep = {} if report is None else report
        for key in ("drawn", "contacts", "mesh_failed"):
            rep.setdefault(key, 0)
        g = as_generator(rng)
        for _ in range(max_tries):
            for t in self.sample(n - len(out), int(g.integers(2**31 - 1))):
                rep["drawn"] += 1
                if skip_contacts and len(branch_contacts(t)):
                    rep["contacts"] += 1
                    continue
                try:
                    out.append((t, to_mesh(t)))
                except (SynVAError, ValueError):
                    rep["mesh_failed"] += 1
                    continue
            if len(out) == n:
                return out
        raise SynVAGenerationError(f"only {len(out)} of {n} V1 trees gave closed surfaces in {max_tries} rounds")

    def healthy_vessel(self, rng: int = 0, *, bifurcation: bool = False, openings=None, max_tries: int = 20,
                       mesh_params=None, report: dict | None = None):
        """One closed V1 vessel for P1's sample stages, with its ends fitted for opening.

        Draws are redrawn, cheapest test first: a tree without a bifurcation when ``bifurcation``
        is asked (before meshing), branches that meet away from a junction
        (:func:`synva_lite.trees.branch_contacts`), implausible radii, then, after
        :func:`synva_lite.trees.to_mesh`, a surface that is not one closed piece, has more than
        :data:`MAX_FACES` faces, or has an end that P1's opening cut cannot open with one loop
        (:func:`synva_lite.procedural.from_tree.fit_openings`).

        Parameters
        ----------
        rng : int
        bifurcation : bool
            Only vessels with a bifurcation (for the bifurcation ostium strategy).
        openings : AssembleParams, optional
            The opening cut (P1's default when omitted).
        max_tries : int
            Trees drawn before giving up.
        mesh_params : MeshParams, optional
            The meshing; by default :data:`FAIL_FAST`: a tree whose first reconstruction fails is
            redrawn, not retried (on 200 seeds the retries of one tree took 27 s; a meshed tree
            costs 2.6 s on average).
        report : dict, optional
            Receives counts ``drawn``, ``unbranched``, ``contacts``, ``implausible``,
            ``mesh_failed``, ``openings_failed`` and the seconds spent meshing (``mesh_seconds``).

        Returns
        -------
        HealthyVessel
            ``draws`` holds ``vessel="V1"``.

        Raises
        ------
        SynVAGenerationError
            When no draw passes within ``max_tries``.
        """
        import time

        from ..procedural.assemble import AssembleParams
        from ..procedural.from_tree import tree_vessel
        from ..trees.reconstruction.mesh import to_mesh
        from ..trees.representation.features import branch_contacts

        check_int("max_tries", max_tries, 1)
        openings = AssembleParams() if openings is None else openings
        rep = {} if report is None else report
        for key in ("drawn", "unbranched", "contacts", "implausible", "mesh_failed", "openings_failed"):
            rep.setdefault(key, 0)
        rep.setdefault("mesh_seconds", 0.0)
        g = as_generator(rng)
        for _ in range(max_tries):
            # the topology first: an unbranched one is redrawn before TreeFlowNet's integration (0.55 s
            # a tree on one core); the stages' streams are independent, so the trees are those of sample()
            parents, geometry_seed = self._topologies(1, int(g.integers(2**31 - 1)))
            seed = int(g.integers(2**31 - 1))
            rep["drawn"] += 1
            if bifurcation and not _branched(parents[0]):
                rep["unbranched"] += 1
                continue
            tree = self._geometry(parents, geometry_seed)[0]
            if len(branch_contacts(tree)):
                rep["contacts"] += 1
                continue
            if _implausible(tree):
                rep["implausible"] += 1
                continue
            t = time.perf_counter()
            try:
                mesh = to_mesh(tree, FAIL_FAST if mesh_params is None else mesh_params)
            except (SynVAError, ValueError):
                rep["mesh_failed"] += 1
                continue
            finally:
                rep["mesh_seconds"] += time.perf_counter() - t
            if len(mesh.faces) > MAX_FACES:
                rep["implausible"] += 1
                continue
            try:
                return tree_vessel(tree, mesh, seed, draws={"vessel": "V1"}, openings=openings)
            except SynVAGenerationError:
                rep["openings_failed"] += 1
        raise SynVAGenerationError(f"no usable V1 vessel in {max_tries} draws: {rep}")

    def labeled_sample(self, rng: int = 0, params=None, *, max_tries: int = 20, sac="p1"):
        """One labeled sample (standard format) on a V1 vessel.

        The sample of :func:`synva_lite.dataset.sources.generated_sample` with seed ``rng``: P1's
        ostium strategy split (a bifurcation strategy draw takes only branched vessels), vessels
        from :meth:`healthy_vessel`, then P1's sac, stitching, openings and labels, or a learned sac
        grown on the opened vessel.

        Parameters
        ----------
        rng : int
            The sample seed.
        params : SampleParams, optional
        max_tries : int
            Trees drawn per vessel attempt (``params.vessel_attempts`` of them).
        sac : "p1" or AneurysmGenerator

        Returns
        -------
        SynVASample
        """
        from ..dataset.sources import generated_sample
        from ..procedural.assemble import SampleParams

        params = SampleParams() if params is None else params
        return generated_sample(int(rng), params, self, sac=sac, max_tries=max_tries)

    # ---- files ------------------------------------------------------------------------------------
    def save(self, path):
        """Write one checkpoint with both models and the statistics (plain data).

        Parameters
        ----------
        path : str or Path

        Returns
        -------
        Path
        """
        from ..checkpoint import save_checkpoint

        return save_checkpoint(path, self._payload(), format=FORMAT)

    def _payload(self) -> dict:
        return {"topology_params": asdict(self.topology_params), "flow_params": asdict(self.flow_params),
                "topology_state": self.topology_model.state_dict(), "flow_state": self.flow_model.state_dict(),
                "stats": self.stats.to_dict(), "meta": self.meta}

    def __reduce__(self):
        # TreeFlowNet's classes are built inside a function, so pickle cannot name them: a worker
        # process (dataset.generate(workers=2)) rebuilds the models from the checkpoint's plain data
        return (_from_payload, (self._payload(), self.checkpoint_sha256))

    @classmethod
    def load(cls, path) -> "V1Generator":
        """Read a checkpoint written by :meth:`save` (``weights_only=True``)."""
        from ..checkpoint import load_checkpoint
        from ..io import file_sha256

        return _from_payload(load_checkpoint(path, format=FORMAT), file_sha256(path))


def _from_payload(d: dict, sha256=None) -> V1Generator:
    """The generator of a checkpoint's plain data (:meth:`V1Generator.load`, and unpickling)."""
    tp = TopologyParams(**d["topology_params"])
    fp_d = dict(d["flow_params"])
    fp_d["block_weights"] = tuple(fp_d["block_weights"])
    fp_d.setdefault("ring_frame", "world")  # checkpoints from before the setting learned world-axis rings
    fp_d.setdefault("position_frame", "world")  # and world-axis steps
    fp = FlowParams(**fp_d)
    topo = build_model(tp)
    topo.load_state_dict(d["topology_state"])
    topo.eval()
    flow = build_flow_model(fp)
    flow.load_state_dict(d["flow_state"])
    flow.eval()
    st = d["stats"]
    stats = TreeStats.from_dict({k: (np.asarray(v) if k != "clip" else v) for k, v in st.items()})
    gen = V1Generator(topo, tp, flow, fp, stats, meta=d.get("meta", {}))
    gen.checkpoint_sha256 = sha256
    return gen


def _implausible(tree: VesselTree) -> bool:
    """Radii spread too wide for one vessel (an undertrained model's few huge rings)."""
    radii = tree.radii
    r_ref = float(max(radii.min(), 0.5 * np.median(radii)))
    return bool(radii.max() > 12 * r_ref)


__all__ = ["V1Generator", "FORMAT", "MAX_FACES", "FAIL_FAST"]
