"""Success statistics of Table 1 (DESIGN §5 protocol): mean ± SE over policy seeds, and each method's paired
difference to BC with a hierarchical bootstrap 95 % CI over seeds and episodes.

Every method is evaluated on the same scenes (``spartn.eval.rollout.trial_seed``), so episode e of policy seed s
is one scene for every method: the paired difference ``d[s, e] = success_method[s, e] − success_BC[s, e]``
removes the scene-to-scene variation that both methods share.
"""

from __future__ import annotations

import numpy as np

N_RESAMPLES = 10_000
BOOTSTRAP_SEED = 0


def mean_se(rates) -> tuple[float, float]:
    """Mean and standard error over seeds, SE = sample std (ddof 1) / √n (0 for one seed)."""
    rates = np.asarray(rates, dtype=np.float64)
    se = float(np.std(rates, ddof=1) / np.sqrt(len(rates))) if len(rates) > 1 else 0.0
    return float(np.mean(rates)), se


def paired_bootstrap(method, baseline, n_resamples: int = N_RESAMPLES, seed: int = BOOTSTRAP_SEED,
                     level: float = 0.95) -> dict:
    """Hierarchical bootstrap CI of the paired mean difference ``mean(method − baseline)``.

    One resample draws S policy seeds with replacement, then, within each drawn seed, E episodes with
    replacement, and averages the paired differences it drew. Only how often each difference value is drawn
    matters to that average, so the within-seed stage is drawn as multinomial counts over the seed's distinct
    difference values (probabilities = their frequencies in the seed): the same distribution as drawing
    episode indices, in O(R·S·K) memory for K distinct values (K ≤ 3 for success flags), all R resamples at
    once from one ``numpy.random.Generator(seed)``.

    Args:
        method, baseline: (S, E) per-episode outcomes (success 0/1), row s = policy seed s, column e = the
            same scene for both (paired).
        n_resamples: R.
        seed: the generator's seed (fixed: same inputs, same interval).
        level: coverage of the percentile interval.
    Returns:
        ``{"mean", "ci_low", "ci_high", "bootstrap_se", "n_seeds", "n_episodes", "n_resamples"}``; ``mean`` is
        the observed mean difference, the bounds the (1 ± level)/2 percentiles of the resampled means.

    Example:
        >>> r = paired_bootstrap(np.ones((2, 3)), np.zeros((2, 3)))  # every episode differs by exactly 1
        >>> r["mean"], r["ci_low"], r["ci_high"]
        (1.0, 1.0, 1.0)
    """
    m = np.asarray(method, dtype=np.float64)
    b = np.asarray(baseline, dtype=np.float64)
    if m.shape != b.shape or m.ndim != 2 or m.size == 0:
        raise ValueError(f"need two non-empty (seeds, episodes) arrays of one shape, got {m.shape} and {b.shape}")
    diff = m - b
    n_seeds, n_episodes = diff.shape
    values, codes = np.unique(diff, return_inverse=True)
    codes = codes.reshape(diff.shape)
    # (S, K): how often seed s shows each distinct difference value.
    freq = np.stack([np.bincount(codes[s], minlength=len(values)) for s in range(n_seeds)]) / n_episodes
    rng = np.random.Generator(np.random.PCG64(seed))
    seeds = rng.integers(0, n_seeds, size=(n_resamples, n_seeds))  # (R, S) seeds drawn
    counts = rng.multinomial(n_episodes, freq[seeds])  # (R, S, K) episodes drawn per value
    resampled = (counts @ values).sum(axis=1) / (n_seeds * n_episodes)  # (R,)
    tail = 100.0 * (1.0 - level) / 2.0
    low, high = np.percentile(resampled, [tail, 100.0 - tail])
    return {
        "mean": float(diff.mean()),
        "ci_low": float(low),
        "ci_high": float(high),
        "bootstrap_se": float(resampled.std()),
        "n_seeds": int(n_seeds),
        "n_episodes": int(n_episodes),
        "n_resamples": int(n_resamples),
    }


#: DESIGN §5's validity gate: (method, required mean gain over BC in success-rate units) on every held-out set,
#: each with a paired CI that excludes 0.
GATE = (("dagger", 0.15), ("dart", 0.10))


def validity_gate(paired: dict, sets, rules=GATE) -> dict:
    """Check the gate on ``paired`` = ``{method: {set: paired_bootstrap result}}``.

    Returns ``{"pass", "sets": {set: {"pass", method: {"required", "mean", "ci_low", "ci_high", "pass"}}}}``.
    A method that was not run (or not paired) on a set fails it, with ``mean`` None.
    """
    out = {"rules": [{"method": m, "min_gain": g} for m, g in rules], "sets": {}}
    for s in sets:
        row = {}
        for name, gain in rules:
            r = paired.get(name, {}).get(s)
            ok = r is not None and r["mean"] >= gain - 1e-12 and r["ci_low"] > 0
            row[name] = {"required": gain, "mean": None if r is None else r["mean"],
                         "ci_low": None if r is None else r["ci_low"], "ci_high": None if r is None else r["ci_high"],
                         "pass": bool(ok)}
        row["pass"] = all(row[name]["pass"] for name, _ in rules)
        out["sets"][s] = row
    out["pass"] = bool(out["sets"]) and all(v["pass"] for v in out["sets"].values())
    return out
