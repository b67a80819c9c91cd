"""SynVA-V1 at CPU scale: the topology GPT (:mod:`synva_lite.v1.topology`)."""

from .topology import GrammarMask, TopologyParams, decode, encode, sample_topologies, train_topology

__all__ = ["encode", "decode", "GrammarMask", "TopologyParams", "train_topology", "sample_topologies"]
