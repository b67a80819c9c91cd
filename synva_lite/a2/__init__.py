"""SynVA-A2 at CPU scale: Adjacent Mesh Tokenization with an ostium prefix and a small OPT decoder."""

from .tokenizer import detokenize, tokenize

__all__ = ["tokenize", "detokenize"]
