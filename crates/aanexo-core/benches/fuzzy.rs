//! One evaluation of the paper's fuzzy system (SPEC §6).
//! Run: `cargo bench -p aanexo-core --bench fuzzy`.

use aanexo_core::fuzzy::{FuzzySystem, PAPER_FIS};
use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let fis = FuzzySystem::from_fis_str(PAPER_FIS).expect("paper fis");
    let mut ws = fis.workspace();
    let mut out = [0.0];
    let mut g = c.benchmark_group("paper_fis");
    // Inside the medium-error band, where all five rules are in play, and outside it.
    for (name, x) in [
        ("evaluate_medium_error", [0.01, 55.0]),
        ("evaluate_high_error", [0.3, 55.0]),
    ] {
        g.bench_function(name, |b| {
            b.iter(|| {
                fis.evaluate(black_box(&x), &mut out, &mut ws);
                out[0]
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
