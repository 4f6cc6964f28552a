"""Campaign designs (orchestrator/campaigns/sampling.py): the loguniform law, Latin-hypercube and
Sobol designs, their seeds, their refusals, and their place in a campaign's definition (resume).

The expected numbers are worked out by hand from the laws' definitions, not by the code under test:
- loguniform(1e9, 3e10): log(value) is uniform on [ln 1e9, ln 3e10] = [20.7233, 24.1244], so its
  mean is 22.4238 (the log of the geometric mean sqrt(3e19) = 5.4772e9) and its standard
  deviation (24.1244 - 20.7233) / sqrt(12) = 0.98180.
- A Latin hypercube of N points puts exactly one point in each of the N strata [k/N, (k+1)/N) of
  every dimension; a monotone law keeps that (the stratum of x is that of its distribution value).
- A scrambled Sobol sequence of 2^m points is a (0, m, 2)-net in its first two dimensions: each of
  the 4 x 4 squares of side 1/4 holds exactly one of 16 points.
"""
import math

import numpy as np
import pytest

from orchestrator.campaigns.resume import open_campaign_folder
from orchestrator.campaigns.sampling import CampaignError, generate_samples, make_definition, parse_vary
from orchestrator.cli import main

BETA = "plant.beta_e=loguniform(1e9,3e10)"


def column(definition, key):
    return np.array([flat[key] for _, _, flat in generate_samples(definition)])


@pytest.mark.parametrize("design", ["mc", "lhs", "sobol"])
def test_loguniform_is_uniform_in_log(design):
    values = column(make_definition(4096, [BETA], [], seed=11, design=design), "plant.beta_e")
    assert values.min() >= 1e9 and values.max() < 3e10
    logs = np.log(values)
    # Monte Carlo: standard error of the mean 0.98180 / sqrt(4096) = 0.0153; 4 of them. The
    # stratified designs are far closer (one point per 1/4096 of the range).
    assert abs(logs.mean() - 22.4238) < (4 * 0.0153 if design == "mc" else 1e-3)
    assert abs(logs.std() - 0.98180) < (0.03 if design == "mc" else 1e-3)
    # half of the draws below the geometric mean 5.4772e9
    assert abs(np.mean(values < 5.4772e9) - 0.5) < (0.04 if design == "mc" else 1e-3)


def test_loguniform_is_not_uniform():
    """The plain uniform law on the same bounds has its median at 1.55e10, not at 5.48e9: the two
    laws are told apart by the test above."""
    values = column(make_definition(4096, ["plant.beta_e=uniform(1e9,3e10)"], [], seed=11, design="lhs"), "plant.beta_e")
    assert np.mean(values < 5.4772e9) == pytest.approx((5.4772e9 - 1e9) / 2.9e10, abs=1e-3)  # 0.1544


def test_latin_hypercube_has_one_sample_per_stratum_in_every_dimension():
    n = 50
    definition = make_definition(n, ["plant.M=uniform(22,33)", BETA, "plant.b2=normal(3,0.5)"], [], seed=5, design="lhs")
    samples = generate_samples(definition)
    m = np.array([flat["plant.M"] for _, _, flat in samples])
    beta = np.array([flat["plant.beta_e"] for _, _, flat in samples])
    b2 = np.array([flat["plant.b2"] for _, _, flat in samples])
    from statistics import NormalDist

    strata = {
        "M": np.floor((m - 22.0) / 11.0 * n),
        "beta_e": np.floor((np.log(beta) - math.log(1e9)) / (math.log(3e10) - math.log(1e9)) * n),
        "b2": np.floor(np.array([NormalDist(3.0, 0.5).cdf(x) for x in b2]) * n),
    }
    for name, stratum in strata.items():
        assert sorted(stratum.astype(int).tolist()) == list(range(n)), name
    # the plain Monte Carlo design does not stratify (50 draws in 50 bins: about 18 bins stay empty)
    mc = column(make_definition(n, ["plant.M=uniform(22,33)"], [], seed=5), "plant.M")
    assert len(set(np.floor((mc - 22.0) / 11.0 * n).astype(int))) < n


def test_sobol_is_balanced():
    n = 16
    definition = make_definition(n, ["plant.M=uniform(22,33)", "plant.b1=uniform(1,6)"], [], seed=9, design="sobol")
    samples = generate_samples(definition)
    u = np.array([((flat["plant.M"] - 22.0) / 11.0, (flat["plant.b1"] - 1.0) / 5.0) for _, _, flat in samples])
    for k in range(2):  # one point in each 1/16 of each dimension
        assert sorted(np.floor(u[:, k] * n).astype(int).tolist()) == list(range(n))
    squares = {(int(a * 4), int(b * 4)) for a, b in u}  # one point in each of the 4 x 4 squares
    assert len(squares) == 16


@pytest.mark.parametrize("design", ["mc", "lhs", "sobol"])
def test_same_seed_same_samples(design):
    vary = ["plant.M=uniform(22,33)", BETA]
    one = generate_samples(make_definition(8, vary, ["plant.b1=0,2"], seed=4, design=design))
    assert one == generate_samples(make_definition(8, vary, ["plant.b1=0,2"], seed=4, design=design))
    assert one != generate_samples(make_definition(8, vary, ["plant.b1=0,2"], seed=5, design=design))
    # each design point is combined with every grid point, as the Monte Carlo draws are
    assert [flat["plant.b1"] for _, _, flat in one[:4]] == [0, 2, 0, 2]
    assert one[0][2]["plant.M"] == one[1][2]["plant.M"] != one[2][2]["plant.M"]


def test_designs_differ():
    vary = ["plant.M=uniform(22,33)"]
    columns = [column(make_definition(8, vary, [], seed=4, design=d), "plant.M").tolist() for d in ("mc", "lhs", "sobol")]
    assert len({tuple(c) for c in columns}) == 3


@pytest.mark.parametrize("spec, words", [
    ("plant.beta_e=loguniform(0,3e10)", ["loguniform(low,high) needs 0 < low", "got low = 0.0"]),
    ("plant.beta_e=loguniform(-1e9,3e10)", ["0 < low"]),
    ("plant.beta_e=loguniform(3e10,1e9)", ["low < high"]),
    ("plant.beta_e=lognormal(1,2)", ["unknown distribution 'lognormal'", "loguniform(low,high)"]),
])
def test_bad_loguniform_specs(spec, words):
    with pytest.raises(CampaignError) as info:
        parse_vary([spec])
    for word in words:
        assert word in str(info.value)


@pytest.mark.parametrize("kwargs, words", [
    ({"samples": 10, "vary": ["plant.M=uniform(22,33)"], "design": "sobol"},
     ["--design sobol needs --samples a power of 2", "10 is not; take 8 or 16"]),
    ({"samples": 0, "grid": ["plant.b1=0,2"], "design": "lhs"}, ["--design lhs", "give --vary"]),
    ({"samples": 4, "vary": ["plant.M=uniform(22,33)"], "design": "halton"}, ["--design 'halton'", "mc, lhs, sobol"]),
])
def test_bad_designs(kwargs, words):
    with pytest.raises(CampaignError) as info:
        make_definition(**kwargs)
    for word in words:
        assert word in str(info.value)


def test_the_command_line_refuses_a_bad_design_in_one_line(capsys, tmp_path):
    code = main(["sweep", "scenarios/step.toml", "--controller", "X.fmu", "--samples", "12", "--design", "sobol",
                 "--vary", "plant.M=uniform(22,33)", "--out", str(tmp_path / "s")])
    err = capsys.readouterr().err
    assert code == 1
    assert err.strip().splitlines() == ["hydroarm sweep: error: --design sobol needs --samples a power of 2 (a Sobol "
                                        "sequence is balanced over 2^m points only): 12 is not; take 8 or 16"]


def test_the_design_is_part_of_the_definition_a_resume_compares(tmp_path):
    vary = ["plant.M=uniform(22,33)"]
    record = {"sweep": make_definition(8, vary, [], seed=1).to_dict()}
    assert record["sweep"]["design"] == "mc"
    assert open_campaign_folder(tmp_path, record) is False  # a new campaign
    assert open_campaign_folder(tmp_path, record) is True  # the same: resumed
    with pytest.raises(CampaignError) as info:
        open_campaign_folder(tmp_path, {"sweep": make_definition(8, vary, [], seed=1, design="lhs").to_dict()})
    assert 'sweep.design: "mc" in the folder, "lhs" now' in str(info.value)


def test_the_report_shows_a_loguniform_law_and_the_design():
    """report.html's parameter table read 'mean'/'std' for every law but uniform (a KeyError for loguniform)."""
    from orchestrator.campaigns.html_report import _definition_section

    definition = make_definition(4, [BETA, "plant.M=normal(22,1)"], [], seed=2, design="lhs")
    rows = [{"plant.beta_e": flat["plant.beta_e"], "plant.M": flat["plant.M"]} for _, _, flat in generate_samples(definition)]
    text = "\n".join(_definition_section({"sweep": definition.to_dict(), "controllers": ["A"]}, rows))
    assert "loguniform(low 1000000000.0, high 30000000000.0)" in text
    assert "normal(mean 22.0, std 1.0)" in text
    assert "design lhs" in text
