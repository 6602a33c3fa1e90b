"""The evaluation budget of a profile: at least `episodes` per set per seed, whatever the set's size (DESIGN §5)."""

from spartn.experiments.runner import trials_per_object


def test_episodes_per_set_become_trials_per_object():
    assert trials_per_object({"episodes": 100, "trials": 5}, 13) == 8  # 104 episodes on the 13 OOD objects
    assert trials_per_object({"episodes": 100, "trials": 5}, 25) == 4  # exactly 100
    assert trials_per_object({"episodes": 100}, 1000) == 1
    assert trials_per_object({"trials": 5}, 13) == 5  # profiles without a budget keep their trials
