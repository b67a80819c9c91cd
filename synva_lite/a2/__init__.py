"""SynVA-A2 at CPU scale: Adjacent Mesh Tokenization with an ostium prefix and a small OPT decoder.

>>> from synva_lite.a2 import A2Params, case_from_sample, train_a2      # doctest: +SKIP
>>> cases = [case_from_sample(s) for s in training_samples]              # doctest: +SKIP
>>> gen, hist = train_a2(cases, A2Params(epochs=12))                     # doctest: +SKIP
>>> sample = synva_lite.editing.add_aneurysm(vessel, ostium, sac=gen)  # doctest: +SKIP

- :mod:`~synva_lite.a2.tokenizer`: MeshAnything V2's Adjacent Mesh Tokenization and its decoder;
- :mod:`~synva_lite.a2.data`: the paper's A2 frame, sac simplification, ostium prefix, cropped cloud;
- :mod:`~synva_lite.a2.corpus`: many P1 training sacs, cheaply (several ostia per P1 vessel);
- :mod:`~synva_lite.a2.encoder`: the point-cloud condition encoder;
- :mod:`~synva_lite.a2.model`: the parameters, the point encoder + OPT, :class:`A2Generator`;
- :mod:`~synva_lite.a2.train`: augmentation, batches, the masked loss, training and fine-tuning;
- :mod:`~synva_lite.a2.grammar`: what every sac's token sequence obeys, as a hard mask, and vertex snapping;
- :mod:`~synva_lite.a2.decoding`: KV-cache decoding under that grammar;
- :mod:`~synva_lite.a2.generate`: post-processing of decoded sacs.
"""

from . import corpus, grammar  # noqa: F401  (a2.corpus, a2.grammar)
from .data import A2Case, OstiumFrame, case_from_labeled, case_from_parts, case_from_sample, sequence
from .decoding import decode
from .model import A2Generator, A2Model, A2Params
from .tokenizer import detokenize, tokenize
from .train import evaluate_loss, train_a2

__all__ = ["A2Case", "OstiumFrame", "case_from_labeled", "case_from_parts", "case_from_sample", "sequence",
           "A2Generator", "A2Model", "A2Params", "decode", "evaluate_loss", "train_a2", "tokenize", "detokenize"]
