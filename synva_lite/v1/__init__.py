"""SynVA-V1 at CPU scale: the topology GPT (:mod:`synva_lite.v1.topology`), TreeFlowNet flow matching
(:mod:`synva_lite.v1.flow`) and the two coupled into labeled samples (:mod:`synva_lite.v1.generator`)."""

from .flow import sample_geometry, train_flow
from .treeflownet import FlowParams
from .generator import V1Generator
from .topology import GrammarMask, TopologyParams, decode, encode, sample_topologies, train_topology

__all__ = ["encode", "decode", "GrammarMask", "TopologyParams", "train_topology", "sample_topologies",
           "FlowParams", "train_flow", "sample_geometry", "V1Generator"]
