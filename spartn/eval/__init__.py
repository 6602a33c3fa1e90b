"""Closed-loop evaluation in the bundled benchmark (paper §4, Table 1): ``spartn.eval.rollout`` (rollouts and
success statistics) and ``spartn.eval.dagger`` (the online baseline, which drives those rollouts)."""
