"""Distributions for robustness studies: parsing ``--vary`` text and drawing variants."""

from __future__ import annotations

import numpy as np
import pytest

from smcde.errors import ScenarioError
from smcde.studies.sampling import SHORT_NAMES, Distribution, parse_vary, sample_variants


@pytest.mark.parametrize(
    ("text", "key", "kind"),
    [("b=uniform(15,30)", "plant.b", "uniform"), ("u_max=normal(0.43, 0.02)", "plant.u_max",
                                                   "normal"),
     ("controller.eta=loguniform(5,20)", "controller.eta", "loguniform")],
    ids=["short-uniform", "short-normal", "dotted-loguniform"],
)
def test_parse_vary(text, key, kind):
    d = parse_vary(text)
    assert (d.key, d.kind) == (key, kind)


@pytest.mark.parametrize(
    ("text", "match"),
    [("b=uniform(30,15)", "lo < hi"), ("bb=uniform(1,2)", "did you mean 'b'"),
     ("b=gauss(1,2)", "unknown distribution"), ("b=uniform(1)", "two finite numbers"),
     ("b", "expected KEY=uniform"), ("c=uniform(1,2)", "cannot be varied")],
    ids=["reversed", "misspelt-key", "unknown-kind", "one-argument", "no-distribution",
         "not-variable"],
)
def test_parse_vary_refuses_bad_text(text, match):
    with pytest.raises(ScenarioError, match=match):
        parse_vary(text)


@pytest.mark.parametrize(
    ("text", "match"),
    [("eta=loguniform(0,2)", "loguniform needs 0 < lo < hi"),
     ("eta=normal(1,-1)", "standard deviation must be >= 0"),
     ("eta=uniform(a,b)", "the arguments must be numbers"),
     ("eta=uniform(1,inf)", "two finite numbers")],
    ids=["loguniform-at-0", "negative-std", "not-numbers", "infinite"],
)
def test_parse_vary_refuses_bad_arguments(text, match):
    with pytest.raises(ScenarioError, match=match):
        parse_vary(text, source="tune.vary")
    with pytest.raises(ScenarioError, match=r"^tune\.vary "):
        parse_vary(text, source="tune.vary")


@pytest.mark.parametrize(("args", "match"), [
    (("plant.b", "uniform", (30.0, 15.0)), "expected lo < hi"),
    (("plant.b", "loguniform", (0.0, 2.0)), "loguniform needs 0 < lo < hi"),
    (("plant.b", "normal", (1.0, float("nan"))), "normal takes two finite numbers"),
    (("plant.bb", "uniform", (1.0, 2.0)), "'plant.bb' is not a key that can be varied"),
    (("controller.c", "uniform", (1.0, 2.0)), "'controller.c' is not a key that can be"),
    (("plant.b", "gauss", (1.0, 2.0)), "expected kind uniform, normal or loguniform"),
    (("plant.b", "uniform", ("1", 2)), r"expected args = \(a, b\), two numbers"),
], ids=["reversed", "log-at-0", "nan", "unknown-key", "c", "kind", "text"])
def test_a_distribution_made_directly_is_checked_like_its_text(args, match):
    # before: Distribution("plant.b", "uniform", (30, 15)) sampled from a reversed range
    with pytest.raises(ScenarioError, match=r"^Distribution\(.*\): " + match):
        Distribution(*args)
    assert Distribution("plant.b", "uniform", (15.0, 30.0)) == parse_vary("b=uniform(15,30)")


def test_every_short_name_is_a_variable_key():
    for name, key in SHORT_NAMES.items():
        assert parse_vary(f"{name}=uniform(1, 2)").key == key


def test_sample_variants_follow_the_order_of_vary_and_the_rng():
    # (determinism for a seed is checked once for the studies, test_montecarlo)
    dists = [parse_vary("b=uniform(15,30)"), parse_vary("eta=normal(10,1)"),
             parse_vary("k=loguniform(0.1,10)")]
    a = sample_variants(dists, 50, 2, np.random.default_rng(9))
    assert list(a) == ["plant.b", "controller.eta", "controller.k"]
    c = sample_variants(dists, 50, 2, np.random.default_rng(10))
    assert not np.array_equal(a["plant.b"], c["plant.b"])


def test_draws_follow_their_distribution():
    dists = [parse_vary("b=uniform(15,30)"), parse_vary("k=loguniform(0.1,10)"),
             parse_vary("eta=normal(10,0.5)")]
    d = sample_variants(dists, 4000, 2, np.random.default_rng(1))
    assert d["plant.b"].min() >= 15 and d["plant.b"].max() < 30
    assert d["controller.k"].min() >= 0.1 and d["controller.k"].max() <= 10
    # log k is uniform on [log 0.1, log 10]: its mean is 0 (std of the mean 2.66 / sqrt(4000))
    assert abs(np.mean(np.log(d["controller.k"]))) < 0.2
    assert abs(np.mean(d["controller.eta"]) - 10) < 0.05
    assert abs(np.std(d["controller.eta"]) - 0.5) < 0.05


@pytest.mark.parametrize("text", ["m=uniform(1,5)", "x0=normal(0,0.1)"], ids=["m", "x0"])
def test_vector_keys_draw_one_column_per_state(text):
    d = sample_variants([parse_vary(text)], 30, 3, np.random.default_rng(2))
    (values,) = d.values()
    assert values.shape == (30, 3)
    assert len(np.unique(values)) == values.size  # every component drawn independently


def test_duplicate_keys_are_refused():
    dists = [parse_vary("b=uniform(15,30)"), parse_vary("plant.b=normal(20,1)"),
             parse_vary("eta=uniform(1,2)")]
    with pytest.raises(ScenarioError, match=r"distributions: plant\.b given more than once"):
        sample_variants(dists, 10, 2, np.random.default_rng(0))
