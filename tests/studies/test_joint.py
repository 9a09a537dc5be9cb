"""Joint normal draws for robustness studies: --vary "KEY1,KEY2=mvnormal(mean, cov)"."""

from __future__ import annotations

import json

import numpy as np
import pytest

import smcde
from smcde.cli import main
from smcde.errors import ResumeError, ScenarioError
from smcde.studies.joint import JointNormal
from smcde.studies.montecarlo import montecarlo
from smcde.studies.sampling import parse_vary, sample_variants

from ..conftest import short
from ..scenario.test_input_gain import motor

MEAN = np.array([4.0e-5, 1.0e-6])
COV = np.array([[1.0e-12, 2.0e-14], [2.0e-14, 1.0e-15]])  # correlation 0.632
TEXT = "Jr,br=mvnormal([4e-5, 1e-6], [[1e-12, 2e-14], [2e-14, 1e-15]])"


def test_parse_gives_the_keys_mean_and_covariance():
    d = parse_vary(TEXT, scenario=motor())
    assert d.keys == ("plant.params.Jr", "plant.params.br")
    np.testing.assert_array_equal(d.mean, MEAN)
    np.testing.assert_array_equal(d.cov, COV)
    assert d.correlation()[0][1] == pytest.approx(2e-14 / np.sqrt(1e-12 * 1e-15), rel=1e-15)
    short_names = parse_vary("b,eta=mvnormal([23, 10], [[4, 1], [1, 1]])")
    assert short_names.keys == ("plant.b", "controller.eta")


def test_sample_mean_and_covariance_are_within_statistical_bounds():
    """N = 40000 draws: the sample mean within 5 standard errors sqrt(C_ii / N), each
    sample covariance within 5 standard errors sqrt((C_ii C_jj + C_ij^2) / N)."""
    count = 40_000
    d = parse_vary(TEXT, scenario=motor())
    drawn = sample_variants([d], count, 2, np.random.default_rng(11))
    x = np.column_stack([drawn["plant.params.Jr"], drawn["plant.params.br"]])
    assert np.all(np.abs(x.mean(axis=0) - MEAN) <= 5 * np.sqrt(np.diag(COV) / count))
    cov = np.cov(x, rowvar=False)
    se = np.sqrt((np.outer(np.diag(COV), np.diag(COV)) + COV ** 2) / count)
    assert np.all(np.abs(cov - COV) <= 5 * se)


def test_the_seed_reproduces_the_draws_and_other_seeds_differ():
    d = parse_vary(TEXT, scenario=motor())
    first = sample_variants([d], 100, 2, np.random.default_rng(5))
    again = sample_variants([d], 100, 2, np.random.default_rng(5))
    other = sample_variants([d], 100, 2, np.random.default_rng(6))
    for key in d.keys:
        np.testing.assert_array_equal(first[key], again[key])
        assert not np.array_equal(first[key], other[key])


def test_a_singular_covariance_draws_an_exact_combination():
    """C = [[1, 2], [2, 4]] (rank 1): the second key is twice the first, up to rounding."""
    d = parse_vary("eta,k=mvnormal([10, 20], [[1, 2], [2, 4]])")
    drawn = sample_variants([d], 1000, 2, np.random.default_rng(0))
    np.testing.assert_allclose(drawn["controller.k"] - 20.0,
                               2.0 * (drawn["controller.eta"] - 10.0), atol=1e-12)


@pytest.mark.parametrize(("text", "match"), [
    ("Jr,br=mvnormal([4e-5], [[1e-12, 0], [0, 1e-13]])",
     r"the mean has shape \(1,\), expected \(2,\): one value per key"),
    ("Jr,br=mvnormal([4e-5, 1e-6], [[1e-12, 0]])",
     r"the covariance has shape \(1, 2\), expected \(2, 2\)"),
    ("Jr,br=mvnormal([4e-5, 1e-6], [[1e-12, 1e-14], [0, 1e-13]])",
     r"the covariance is not symmetric \(largest \|C - C\^T\| = 1e-14\)"),
    ("Jr,br=mvnormal([4e-5, 1e-6], [[1e-12, 1e-11], [1e-11, 1e-13]])",
     r"the covariance is not positive semi-definite \(smallest eigenvalue -9.46e-12\)"),
    ("Jr=mvnormal([4e-5], [[1e-12]])", r"mvnormal needs at least two keys"),
    ("Jr,Jr=mvnormal([1, 1], [[1, 0], [0, 1]])", r"a key is given twice"),
    ("Jr,m=mvnormal([1, 1], [[1, 0], [0, 1]])",
     r"controller.m has one value per component or channel; mvnormal draws scalar keys"),
    ("Jr,Lm=mvnormal([1, 1], [[1, 0], [0, 1]])", r"'Lm' cannot be varied"),
    ("Jr,br=mvnormal([1, 2], [[1, 0], [0, x]])", r"expected mvnormal\(\[mean1, mean2"),
    ("Jr,br=mvnormal([1, 2], [[1, 0], [0]])", r"the mean and the covariance must be lists of "
                                              r"numbers \(rows of equal length\)"),
], ids=["mean-shape", "cov-shape", "asymmetric", "not-psd", "one-key", "repeated",
        "vector-key", "unknown-key", "not-numbers", "ragged"])
def test_bad_joint_normals_are_refused_in_one_line(text, match):
    with pytest.raises(ScenarioError, match=r"^--vary '.*': " + match) as info:
        parse_vary(text, source="--vary", scenario=motor())
    assert "\n" not in str(info.value)


def test_a_joint_normal_made_directly_is_checked():
    with pytest.raises(ScenarioError, match=r"not positive semi-definite"):
        JointNormal(keys=("plant.b", "controller.eta"), mean=(1.0, 2.0),
                    cov=((1.0, 2.0), (2.0, 1.0)))


def test_a_key_in_a_joint_normal_and_alone_is_refused():
    dists = [parse_vary("b,eta=mvnormal([23, 10], [[4, 1], [1, 1]])"),
             parse_vary("b=uniform(15, 30)")]
    with pytest.raises(ScenarioError, match="plant.b given more than once"):
        sample_variants(dists, 10, 2, np.random.default_rng(0))


def test_montecarlo_reports_the_requested_and_drawn_correlations(tmp_path, capsys):
    out = tmp_path / "mc"
    assert main(["montecarlo", str(_motor_file(tmp_path)), "--samples", "60", "--seed", "3",
                 "--vary", TEXT, "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    (entry,) = summary["correlations"]
    assert entry["keys"] == ["plant.params.Jr", "plant.params.br"]
    assert entry["requested"][0][1] == pytest.approx(0.632455532, rel=1e-9)
    rows = np.genfromtxt(out / "variants.csv", delimiter=",", names=True)
    drawn = np.corrcoef(rows["plantparamsJr"], rows["plantparamsbr"])[0, 1]
    assert entry["sample"][0][1] == pytest.approx(drawn, rel=1e-6)  # csv keeps 10 digits
    assert f"requested [1.000 0.632; 0.632 1.000], drawn (60 samples) [1.000 " \
           f"{entry['sample'][0][1]:.3f};" in printed
    # b follows each variant's Jr
    np.testing.assert_allclose(rows["plantb"], 0.042 / (8.4 * rows["plantparamsJr"]),
                               rtol=1e-9)


def _motor_file(tmp_path):
    path = tmp_path / "motor.toml"
    sc = motor(simulation__t_final=0.2)
    path.write_text(sc.to_toml())
    return path


def test_the_checkpoint_fingerprint_holds_the_covariance(tmp_path):
    def stop(done, total):
        raise KeyboardInterrupt
    sc = short("paper-motor-feasible", 0.2, controller__b_hat=23.0)
    first = [parse_vary("b,eta=mvnormal([23, 10.5], [[4, 1], [1, 1]])")]
    with pytest.raises(KeyboardInterrupt):
        montecarlo(sc, first, 40, rng=1, chunk_size=20, checkpoint_dir=tmp_path / "p",
                   progress=stop)
    changed = [parse_vary("b,eta=mvnormal([23, 10.5], [[4, -1], [-1, 1]])")]
    with pytest.raises(ResumeError):
        montecarlo(sc, changed, 40, rng=1, chunk_size=20, checkpoint_dir=tmp_path / "p",
                   resume=True)
    resumed = montecarlo(sc, first, 40, rng=1, chunk_size=20, checkpoint_dir=tmp_path / "p",
                         resume=True)
    full = montecarlo(sc, first, 40, rng=1, chunk_size=20)
    np.testing.assert_array_equal(resumed.batch.variants["plant.b"],
                                  full.batch.variants["plant.b"])
    np.testing.assert_array_equal(resumed.batch.metrics["rms_tracking_error"],
                                  full.batch.metrics["rms_tracking_error"])


def test_the_python_api_takes_a_joint_normal():
    d = smcde.parse_vary("b,eta=mvnormal([23, 10.5], [[4, 1], [1, 1]])")
    result = montecarlo(short("paper-motor-feasible", 0.2, controller__b_hat=23.0), [d], 30,
                        rng=2)
    assert set(result.batch.variants) == {"plant.b", "controller.eta"}
    assert result.summary()["correlations"][0]["samples"] == 30


# -- [montecarlo.derived]: keys computed per sample from the drawn parameters --

def _split_motor(**changes):
    params = {"kt": 0.042, "Rm": 8.4, "Jr": 4.0e-5, "br": 1.0e-6, "Jm": 1.5e-5, "Jl": 2.5e-5}
    values = {"plant__params": params, "simulation__t_final": 0.2,
              "montecarlo__derived": {"plant.params.Jr": "Jm + Jl"}, **changes}
    return motor(**values)


def test_derived_inertia_is_the_sum_of_each_sample_draws_and_b_follows():
    sc = _split_motor()
    dists = [parse_vary("Jm,Jl=mvnormal([1.5e-5, 2.5e-5], [[1e-12, -5e-13], [-5e-13, 1e-12]])",
                        scenario=sc)]
    result = montecarlo(sc, dists, 30, rng=8)
    v = result.batch.variants
    np.testing.assert_array_equal(v["plant.params.Jr"],
                                  v["plant.params.Jm"] + v["plant.params.Jl"])
    np.testing.assert_allclose(v["plant.b"], 0.042 / (8.4 * v["plant.params.Jr"]), rtol=1e-15)
    assert result.summary()["derived"] == {"plant.params.Jr": "Jm + Jl"}
    again = result.batch.scenario_of(3)
    assert again.plant.params["Jr"] == v["plant.params.Jr"][3]
    assert smcde.scenario_from_dict(sc.to_dict()).montecarlo.derived == sc.montecarlo.derived


def test_a_parameter_not_drawn_takes_its_scenario_value():
    sc = _split_motor()
    result = montecarlo(sc, [parse_vary("Jm=uniform(1e-5, 2e-5)", scenario=sc)], 10, rng=1)
    v = result.batch.variants
    np.testing.assert_array_equal(v["plant.params.Jr"], v["plant.params.Jm"] + 2.5e-5)


@pytest.mark.parametrize(("derived", "match"), [
    ({"plant.params.Jx": "Jm"}, r"montecarlo.derived.plant.params.Jx: not a scalar batch key"),
    ({"plant.params.Jr": "Jm * t"}, r"montecarlo.derived.plant.params.Jr: = 'Jm \* t' "
                                    r"depends on t, but a derived value is one number"),
    ({"plant.params.Jr": 3.0}, r"montecarlo.derived.plant.params.Jr: = 3.0 is invalid: "
                               r"expected an expression"),
    ({"plant.params.Jr": "Jm + Jl", "plant.params.br": "Jr * 0.01"},
     r"montecarlo.derived.plant.params.Jr: is derived, and montecarlo.derived."
     r"plant.params.br uses Jr"),
    ({"controller.m": "Jm"}, r"montecarlo.derived.controller.m: not a scalar batch key"),
], ids=["unknown-target", "time", "number", "chain", "vector"])
def test_bad_derived_tables_are_refused_naming_the_key(derived, match):
    with pytest.raises(ScenarioError, match=match):
        _split_motor(montecarlo__derived=derived)


def test_a_derived_key_that_is_also_drawn_is_refused():
    sc = _split_motor()
    with pytest.raises(ScenarioError, match=r"montecarlo.derived.plant.params.Jr: "
                                            r"plant.params.Jr is also drawn"):
        montecarlo(sc, [parse_vary("Jr=uniform(1e-5, 2e-5)", scenario=sc)], 5, rng=1)


def test_a_derived_value_that_is_not_finite_is_refused():
    sc = _split_motor(montecarlo__derived={"plant.params.br": "1 / (Jm - 1.5e-5)"})
    with pytest.raises(ScenarioError, match=r"is inf at samples \[0, 1, 2\] \(sample 0: "
                                            r"Jm = 1.5e-05\)"):
        montecarlo(sc, [parse_vary("Jl=uniform(1e-5, 2e-5)", scenario=sc)], 3, rng=1)


@pytest.mark.parametrize("text", ["b=uniform(100, 150)",
                                  "b,eta=mvnormal([125, 2], [[1, 0], [0, 1]])"],
                         ids=["alone", "joint"])
def test_varying_an_expression_b_is_refused_when_parsed(text):
    with pytest.raises(ScenarioError, match=r"^--vary '.*': plant.b = 'kt / \(Rm \* Jr\)' "
                                            r"follows \[plant.params\]; vary the parameters"):
        parse_vary(text, source="--vary", scenario=motor())
