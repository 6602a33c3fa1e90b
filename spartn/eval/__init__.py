"""Closed-loop evaluation of policies in the bundled benchmark (paper §4, Table 1): ``spartn.eval.rollout``."""
