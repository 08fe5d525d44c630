//! The engine's own checks; MATLAB semantics against references are in the Python tests.

use super::*;

fn paper() -> FuzzySystem {
    FuzzySystem::from_fis_str(PAPER_FIS).unwrap()
}

fn eval1(fis: &FuzzySystem, x: &[f64]) -> (f64, u32) {
    let mut ws = fis.workspace();
    let mut out = [0.0];
    let f = fis.evaluate(x, &mut out, &mut ws);
    (out[0], f)
}

#[test]
fn paper_system_spans_spec_range() {
    let fis = paper();
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for i in 0..=200 {
        for j in 0..=100 {
            let e = -0.2 + 0.4 * i as f64 / 200.0;
            let (l, f) = eval1(&fis, &[e, j as f64]);
            assert_eq!(f, 0);
            lo = lo.min(l);
            hi = hi.max(l);
        }
    }
    // SPEC §6: with MATLAB's centroid λ spans about 1.69 … 13.31.
    assert!(
        (lo - 1.69).abs() < 0.01 && (hi - 13.31).abs() < 0.01,
        "{lo} {hi}"
    );
}

#[test]
fn round_trip_is_identical() {
    let fis = paper();
    let text = fis.to_fis_string();
    let back = FuzzySystem::from_fis_str(&text).unwrap();
    assert_eq!(back.spec(), fis.spec());
    assert_eq!(back.to_fis_string(), text);
}

#[test]
fn flags() {
    let fis = paper();
    let (_, f) = eval1(&fis, &[4.0, 50.0]);
    assert_eq!(f & INPUT_OUT_OF_RANGE, INPUT_OUT_OF_RANGE);
    let (v, f) = eval1(&fis, &[f64::NAN, 50.0]);
    assert_eq!((v, f), (7.5, INVALID_INPUT));
}

#[test]
fn parser_errors_name_the_line() {
    let cases = [
        (
            "MF2='M':'gbellmf',[0.05 3 0]",
            "MF2='M':'gbellmf',[0.05 3]",
            "line 19: gbellmf takes 3 parameters, got 2",
        ),
        (
            "MF2='M':'gbellmf',[0.05 3 0]",
            "MF2='M':'bellmf',[0.05 3 0]",
            "line 19: unknown membership function type 'bellmf'",
        ),
        ("[Rules]", "[Rulez]", "line 38: unknown section [Rulez]"),
        (
            "NumRules=5",
            "NumRules=4",
            "NumRules=4 but [Rules] has 5 rules",
        ),
        (
            "NumInputs=2",
            "NumInputs=3",
            "NumInputs=3 but the file has 2 [InputN] sections",
        ),
        (
            "2 3, 1 (1) : 1",
            "2 4, 1 (1) : 1",
            "line 41: input 2 ('effort') has 3 membership functions, not 4 in rule '2 4, 1 (1) : 1'",
        ),
        (
            "2 3, 1 (1) : 1",
            "2 3 1 (1) : 1",
            "line 41: no ',' between inputs and outputs",
        ),
        (
            "2 3, 1 (1) : 1",
            "2 3, 1 (1) : 3",
            "connection '3' is not 1 (AND) or 2 (OR)",
        ),
        (
            "AndMethod='min'",
            "AndMethod='avg'",
            "line 8: AndMethod 'avg' is not supported",
        ),
        (
            "NumMFs=3\nMF1='NH'",
            "NumMFs=2\nMF1='NH'",
            "[Input1]: NumMFs=2 but 3 MF lines follow",
        ),
        (
            "MF1='Low':'trapmf',[0 0 20 40]",
            "MF1='Low':'trapmf',[0 30 20 40]",
            "MF1 'Low': trapmf needs a <= b <= c <= d",
        ),
        (
            "Range=[0 15]",
            "Range=[15 0]",
            "Output1 'lambda': Range must be [lo hi] with lo < hi",
        ),
        (
            "Version=2.0",
            "Colour='red'",
            "line 4: unknown key 'Colour' in [System]",
        ),
        (
            "DefuzzMethod='centroid'",
            "DefuzzMethod='wtaver'",
            "DefuzzMethod 'wtaver' is only for Sugeno systems",
        ),
    ];
    for (old, new, want) in cases {
        assert!(PAPER_FIS.contains(old), "{old}");
        let e = FuzzySystem::from_fis_str(&PAPER_FIS.replacen(old, new, 1)).unwrap_err();
        assert!(e.contains(want), "{new}: got '{e}', want '{want}'");
    }
}
