"""Batches on a Dask cluster (an in-process LocalCluster) equal the local run."""

from __future__ import annotations

import numpy as np
import pytest

import smcde
from smcde.engine.variants import BATCH_METRICS

from ..conftest import short


def test_dask_local_cluster_equals_the_local_run():
    pytest.importorskip("distributed")
    from smcde.engine.cluster import cluster_client

    sc = short("liu-motor", 0.5)
    variants = {"plant.b": np.linspace(100.0, 160.0, 2500),
                "controller.eta": np.linspace(10.5, 15.0, 2500)}
    local = smcde.simulate_batch(sc, variants)
    with cluster_client(workers=2) as client:
        remote = smcde.simulate_batch(sc, variants, scheduler=client, chunk_size=1000)
    for key in BATCH_METRICS:
        np.testing.assert_array_equal(local.metrics[key], remote.metrics[key])
