"""The fuzzy engine against MATLAB's definitions (a small reference written from the Fuzzy Logic
Toolbox documentation) and against scikit-fuzzy, an independent implementation."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from fuzzy_reference import aggregate, defuzz, evalfis, firing_strengths, mf, skfuzzy_paper

import aanexo
from aanexo import FisError, FuzzySystem
from aanexo.fuzzy import FLAG_INPUT_OUT_OF_RANGE, FLAG_NO_RULE_FIRED

# Each MF type with ordinary and degenerate parameters (MATLAB accepts all of these).
MF_CASES = {
    "trimf": [(1, 3, 6), (2, 2, 6), (1, 4, 4), (3, 3, 3)],
    "trapmf": [(1, 2, 4, 6), (0, 0, 2, 4), (1, 2, 5, 5), (2, 2, 4, 4), (1, 3, 3, 6)],
    "gaussmf": [(0.7, 3), (-1.2, 2)],
    "gauss2mf": [(0.5, 2, 1.0, 4), (0.5, 4, 1.0, 2)],
    "gbellmf": [(1.5, 2, 3), (0.05, 3, 0), (2, 0, 3), (2, -1, 3), (1, 0.5, 3)],
    "sigmf": [(2, 3), (-4, 3), (0, 3)],
    "dsigmf": [(5, 2, 5, 7), (2, 5, 2, 1)],
    "psigmf": [(2, 3, -5, 8), (1, 1, 1, 4)],
    "zmf": [(2, 5), (3, 3), (5, 2)],
    "smf": [(2, 5), (3, 3), (5, 2)],
    "pimf": [(1, 3, 4, 7), (2, 2, 5, 5), (1, 4, 4, 7)],
    "linzmf": [(2, 5), (3, 3)],
    "linsmf": [(2, 5), (3, 3)],
}


def single_mf_system(kind: str, params) -> FuzzySystem:
    p = " ".join(str(v) for v in params)
    text = f"""[System]
Name='one'
Type='mamdani'
NumInputs=1
NumOutputs=1
NumRules=1
[Input1]
Name='x'
Range=[-1 10]
NumMFs=1
MF1='m':'{kind}',[{p}]
[Output1]
Name='y'
Range=[0 1]
NumMFs=1
MF1='o':'trimf',[0 0.5 1]
[Rules]
1, 1 (1) : 1
"""
    return FuzzySystem(text)


@pytest.mark.parametrize(("kind", "params"), [(k, p) for k, ps in MF_CASES.items() for p in ps])
def test_membership_functions_match_matlab_definitions(kind, params):
    fis = single_mf_system(kind, params)
    # A fine grid plus every breakpoint and its neighbours: the edges are where MFs go wrong.
    x = np.linspace(-1, 10, 2201)
    edges = np.array([v for p in params for v in (p, np.nextafter(p, -99), np.nextafter(p, 99))])
    mids = np.array([(a + b) / 2 for a, b in itertools.combinations(params, 2)])
    x = np.concatenate([x, edges, mids])
    ours = fis.membership(0, 0, x)
    ref = mf(kind, params, x)
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-15, err_msg=f"{kind}{params}")


def test_documented_edge_values():
    def at(kind, params, x):
        return float(single_mf_system(kind, params).membership(0, 0, [x])[0])

    assert at("trapmf", (0, 0, 20, 40), 0.0) == 1.0  # shoulder: MATLAB accepts it
    assert at("trapmf", (0, 0, 20, 40), 30.0) == 0.5
    assert at("trimf", (2, 2, 6), 2.0) == 1.0
    assert at("gbellmf", (2, 0, 3), 3.0) == 0.5
    assert at("gbellmf", (2, -1, 3), 3.0) == 0.0
    assert at("smf", (3, 3), 3.0) == 1.0 and at("smf", (3, 3), 2.999) == 0.0
    assert at("zmf", (3, 3), 3.0) == 1.0 and at("zmf", (3, 3), 3.001) == 0.0
    assert at("linzmf", (3, 3), 3.0) == 0.0 and at("linsmf", (3, 3), 3.0) == 1.0
    assert at("zmf", (-0.06, -0.04), -0.05) == pytest.approx(0.5, abs=1e-15)


METHODS = {
    "AndMethod": ["min", "prod"],
    "OrMethod": ["max", "probor"],
    "ImpMethod": ["min", "prod"],
    "AggMethod": ["max", "sum", "probor"],
    "DefuzzMethod": ["centroid", "bisector", "mom", "lom", "som"],
}

# Three inputs, two outputs, with don't-care, NOT, OR, weights and an output the rule ignores.
RICH = """[System]
Name='rich'
Type='mamdani'
NumInputs=3
NumOutputs=2
NumRules=6
AndMethod='{AndMethod}'
OrMethod='{OrMethod}'
ImpMethod='{ImpMethod}'
AggMethod='{AggMethod}'
DefuzzMethod='{DefuzzMethod}'
[Input1]
Name='a'
Range=[0 10]
NumMFs=3
MF1='lo':'trapmf',[0 0 2 5]
MF2='mid':'gaussmf',[1.5 5]
MF3='hi':'smf',[5 9]
[Input2]
Name='b'
Range=[-1 1]
NumMFs=2
MF1='neg':'linzmf',[-0.8 0.3]
MF2='pos':'sigmf',[6 0.2]
[Input3]
Name='c'
Range=[0 1]
NumMFs=2
MF1='x':'pimf',[0 0.2 0.4 0.7]
MF2='y':'gauss2mf',[0.1 0.6 0.2 0.8]
[Output1]
Name='u'
Range=[-5 5]
NumMFs=3
MF1='n':'trimf',[-5 -5 0]
MF2='z':'gbellmf',[1.5 2 0]
MF3='p':'trapmf',[0 3 5 5]
[Output2]
Name='v'
Range=[0 100]
NumMFs=2
MF1='low':'zmf',[10 60]
MF2='high':'dsigmf',[0.2 40 0.3 90]
[Rules]
1 1 0, 1 2 (1) : 1
2 0 1, 2 0 (0.7) : 1
3 2 2, 3 1 (1) : 2
-1 2 0, -2 2 (0.5) : 1
0 -1 2, 1 -1 (1) : 2
2 2 2, 0 1 (0.3) : 1
"""


@pytest.mark.parametrize(
    "methods",
    [dict(zip(METHODS, combo, strict=True)) for combo in itertools.product(*METHODS.values())],
    ids=lambda m: "-".join(m.values()),
)
def test_operators_and_defuzzifiers_match_matlab_reference(methods):
    fis = FuzzySystem(RICH.format(**methods))
    rng = np.random.default_rng(11)
    x = np.column_stack([rng.uniform(0, 10, 60), rng.uniform(-1, 1, 60), rng.uniform(0, 1, 60)])
    ours = fis.evaluate(x)
    ref = np.array([evalfis(fis, row) for row in x])
    if methods["DefuzzMethod"] == "centroid":
        np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-12)
        return
    # The other defuzzifiers pick sample points (maxima, the half-area point), so they hinge on
    # exact ties that one ulp of exp() between two libms can break. Check the aggregated set
    # against the reference, then the pick on our own set.
    for row, y in zip(x, ours, strict=True):
        firing = firing_strengths(fis, row)
        for o in range(2):
            xs, mu = fis.aggregate(row, o)
            np.testing.assert_allclose(mu, aggregate(fis, firing, o)[1], rtol=0, atol=1e-12)
            lo, hi = fis.outputs[o].range
            assert y[o] == pytest.approx(
                defuzz(xs, mu, methods["DefuzzMethod"], (lo + hi) / 2), abs=1e-12
            )
    assert np.mean(np.abs(ours - ref) < 1e-12) > 0.95


def test_paper_system_default_centroid_matches_matlab_formula():
    """The 101-point plain-sum centroid, on a grid over the interesting region and beyond."""
    fis = FuzzySystem.paper()
    assert fis.num_samples == 101 and fis.methods[-1] == "centroid"
    e = np.concatenate([np.linspace(-0.12, 0.12, 61), [-3.0, -1.0, 1.0, 3.0]])
    a = np.linspace(0, 100, 41)
    x = np.array([(ei, ai) for ei in e for ai in a])
    ours = fis.evaluate(x)[:, 0]
    ref = np.array([evalfis(fis, row)[0] for row in x])
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-12)
    # SPEC §6: λ spans about 1.69 … 13.31, never 15.
    assert ours.min() == pytest.approx(1.69, abs=0.01)
    assert ours.max() == pytest.approx(13.31, abs=0.01)


def test_paper_system_against_scikit_fuzzy_at_fine_resolution():
    """scikit-fuzzy's control API (its own rule engine, fuzzifier and centroid) on very fine
    universes; aanexo with a very fine output sampling. Both approach the continuous system."""
    n_fine = 400_001
    text = (
        FuzzySystem.paper()
        .to_fis_string()
        .replace("DefuzzMethod='centroid'", f"DefuzzMethod='centroid'\nNumSamplePoints={n_fine}")
    )
    ours = FuzzySystem(text)
    assert ours.num_samples == n_fine

    sim = skfuzzy_paper(600_001, 20_001, n_fine)
    worst = 0.0
    for e in (-0.2, -0.05, -0.03, 0.0, 0.02, 0.045, 0.07):
        for a in (0, 30, 50, 70, 100):
            sim.input["error"] = e
            sim.input["effort"] = a
            sim.compute()
            worst = max(worst, abs(sim.output["lambda"] - ours.evaluate([e, a])[0]))
    print(f"worst |aanexo - scikit-fuzzy| = {worst:.2e}")
    assert worst < 1e-4, worst


def test_fine_and_matlab_centroids_differ_as_spec_says():
    """MATLAB's 101-point sum is not the continuous centroid; the difference is real."""
    coarse = FuzzySystem.paper()
    fine = FuzzySystem(
        coarse.to_fis_string().replace("[Input1]", "NumSamplePoints=20001\n\n[Input1]")
    )
    x = np.array([[0.0, 90.0], [0.0, 10.0], [0.0, 50.0]])
    assert np.abs(coarse.evaluate(x) - fine.evaluate(x)).max() > 1e-3


SUGENO = """[System]
Name='tsk'
Type='sugeno'
NumInputs=2
NumOutputs=1
NumRules=3
AndMethod='{and_}'
OrMethod='probor'
ImpMethod='prod'
AggMethod='sum'
DefuzzMethod='{defuzz}'
[Input1]
Name='x'
Range=[0 1]
NumMFs=2
MF1='s':'trimf',[0 0 1]
MF2='l':'trimf',[0 1 1]
[Input2]
Name='y'
Range=[0 2]
NumMFs=2
MF1='s':'gaussmf',[0.5 0]
MF2='l':'gaussmf',[0.5 2]
[Output1]
Name='z'
Range=[-10 10]
NumMFs=3
MF1='c':'constant',[2]
MF2='lin':'linear',[1.5 -2 0.5]
MF3='flat':'constant',[-3]
[Rules]
1 1, 1 (1) : 1
2 2, 2 (0.6) : 1
1 2, 3 (1) : 2
"""


@pytest.mark.parametrize(
    ("and_", "defuzz"), [("prod", "wtaver"), ("min", "wtaver"), ("prod", "wtsum")]
)
def test_sugeno_matches_matlab_reference(and_, defuzz):
    fis = FuzzySystem(SUGENO.format(and_=and_, defuzz=defuzz))
    assert fis.kind == "sugeno"
    rng = np.random.default_rng(2)
    x = np.column_stack([rng.uniform(0, 1, 50), rng.uniform(0, 2, 50)])
    ref = np.array([evalfis(fis, row) for row in x])
    np.testing.assert_allclose(fis.evaluate(x), ref, rtol=0, atol=1e-12)


def test_flags_and_matlab_edge_behaviour():
    fis = FuzzySystem.paper()
    y, f = fis.evaluate([4.0, 50.0], flags=True)
    assert f == FLAG_INPUT_OUT_OF_RANGE and y[0] == pytest.approx(evalfis(fis, [4.0, 50.0])[0])
    # A rule base with a hole: nothing fires, the output is the middle of its range.
    holey = FuzzySystem(single_mf_system("trimf", (1, 3, 6)).to_fis_string())
    y, f = holey.evaluate([8.0], flags=True)
    assert f == FLAG_NO_RULE_FIRED and y[0] == 0.5
    ys, fs = holey.evaluate([[8.0], [3.0], [12.0]], flags=True)
    assert fs.tolist() == [FLAG_NO_RULE_FIRED, 0, FLAG_NO_RULE_FIRED | FLAG_INPUT_OUT_OF_RANGE]
    with pytest.raises(ValueError, match=r"x: contains NaN or infinity \(row 1\)"):
        fis.evaluate([[0, 1], [np.nan, 2]])
    with pytest.raises(ValueError, match=r"x: expected shape \(2,\) or \(m, 2\), got \(3,\)"):
        fis.evaluate([1, 2, 3])


SYSTEMS = [
    FuzzySystem.paper().to_fis_string(),
    RICH.format(
        AndMethod="prod", OrMethod="probor", ImpMethod="prod", AggMethod="sum", DefuzzMethod="som"
    ),
    SUGENO.format(and_="min", defuzz="wtsum"),
] + [single_mf_system(k, ps[0]).to_fis_string() for k, ps in MF_CASES.items()]


@pytest.mark.parametrize("text", SYSTEMS, ids=range(len(SYSTEMS)))
def test_fis_round_trip(text, tmp_path):
    a = FuzzySystem(text)
    p = tmp_path / "a.fis"
    a.to_fis(p)
    b = FuzzySystem.from_fis(p)
    assert b.to_fis_string() == a.to_fis_string()
    assert (b.inputs, b.outputs, b.rules, b.methods) == (a.inputs, a.outputs, a.rules, a.methods)


def test_inspection_api():
    fis = FuzzySystem.paper()
    err, eff = fis.inputs
    assert err.range == (-np.pi, np.pi) and [m.name for m in err.mfs] == ["NH", "M", "PH"]
    assert eff.mfs[0] == aanexo.fuzzy.MembershipFunction("Low", "trapmf", (0, 0, 20, 40))
    assert fis.rules[2] == aanexo.fuzzy.Rule((2, 3), (1,), 1.0, "and")
    X, Y, Z = fis.surface(n=21, xlim=(-0.1, 0.1))
    assert X.shape == Y.shape == Z.shape == (21, 21)
    np.testing.assert_allclose(Z[3, 7], fis.evaluate([X[3, 7], Y[3, 7]])[0])
    xs, mu = fis.aggregate([0.0, 90.0])
    assert len(xs) == 101 and ((xs * mu).sum() / mu.sum()) == pytest.approx(
        fis.evaluate([0.0, 90.0])[0]
    )
    np.testing.assert_allclose(fis.membership("effort", "Medium", [30, 50]), [0.5, 1.0])


def test_file_errors(tmp_path):
    with pytest.raises(FisError, match="no such file"):
        FuzzySystem.from_fis(tmp_path / "none.fis")
    bad = tmp_path / "bad.fis"
    bad.write_text(
        FuzzySystem.paper().to_fis_string().replace("'gbellmf',[0.05 3 0]", "'bell',[1]")
    )
    with pytest.raises(
        FisError, match=rf"^{bad}: line 19: unknown membership function type 'bell'"
    ):
        FuzzySystem.from_fis(bad)
    bad.write_text("[Input1]\nName='x'\n")
    with pytest.raises(FisError, match="no \\[System\\] section"):
        FuzzySystem.from_fis(bad)
