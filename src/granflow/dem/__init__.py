"""Discrete-element simulations on LIGGGHTS: the engine seam, decks, parsers and the paper's set-ups."""
