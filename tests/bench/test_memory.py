"""``spartn bench memory``: a training process's heap does not grow with the augmented set (issue 21)."""

from __future__ import annotations

import sys

import pytest

from spartn.bench.memory import bench_memory


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_heap_stays_flat_while_the_augmented_set_grows_tenfold():
    r = bench_memory(multiples=(1, 10), base_samples=600, image_size=96, steps=4)
    small, large = r["rows"]
    assert (small["augmented_samples"], large["augmented_samples"]) == (600, 6000)
    grown = large["images_mb"] - small["images_mb"]  # 149 MiB more images
    assert grown > 140
    # held in RAM, the heap would grow by those 149 MiB; streamed, by what a few batches touch. Read after malloc's
    # free memory is released: unreleased, the same run's heap varied by ±25 MiB (a CI run failed on 55.6 MiB)
    assert large["heap_released"] and small["heap_released"]
    assert large["after_train"]["RssAnon"] - small["after_train"]["RssAnon"] < 0.25 * grown
    # the images are read through the mapped cache (its pages are the page cache's: shared, reclaimable)
    assert large["after_load"]["CacheRss"] == 0 < large["after_train"]["CacheRss"]
