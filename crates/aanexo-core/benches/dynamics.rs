//! Per-call cost of the dynamics algorithms on the paper's 4-DOF model.
//! Run: `cargo bench -p aanexo-core --bench dynamics`.

use aanexo_core::control::MomentumObserver;
use aanexo_core::dynamics::{
    controller_terms, coriolis_matrix, forward_dynamics, gravity, mass_matrix, regressor, rnea,
};
use aanexo_core::{Data, Model, PAPER_MODEL_TOML};
use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let model = Model::from_toml_str(PAPER_MODEL_TOML).expect("paper model");
    let mut data = Data::new(&model);
    let q = [0.3, -0.5, 0.8, 1.1];
    let qd = [0.4, -0.2, 0.7, -1.3];
    let qdd = [1.0, 0.5, -0.8, 2.0];
    let tau = [0.5, -1.0, 2.0, 0.3];
    let mut g = c.benchmark_group("paper_model");
    g.bench_function("rnea", |b| {
        b.iter(|| {
            rnea(
                &model,
                &mut data,
                black_box(&q),
                black_box(&qd),
                black_box(&qdd),
                None,
            )[0]
        })
    });
    g.bench_function("regressor", |b| {
        b.iter(|| {
            regressor(
                &model,
                &mut data,
                black_box(&q),
                black_box(&qd),
                black_box(&qdd),
            )[0]
        })
    });
    {
        // One observer step on top of the controller's terms (which the tick computes anyway).
        let (m, c, g0) = {
            let (m, c, g0) = controller_terms(&model, &mut data, &q, &qd);
            (m.to_vec(), c.to_vec(), g0.to_vec())
        };
        let fr = data.friction.clone();
        let mut obs = MomentumObserver::new(vec![20.0; 4]).unwrap();
        let mut t = 0.0;
        g.bench_function("observer_update", |b| {
            b.iter(|| {
                t += 0.004;
                obs.update(t, black_box(&qd), &m, &c, &g0, &fr, black_box(&tau))[0]
            })
        });
    }
    g.bench_function("mass_matrix", |b| {
        b.iter(|| mass_matrix(&model, &mut data, black_box(&q))[0])
    });
    g.bench_function("coriolis_matrix", |b| {
        b.iter(|| coriolis_matrix(&model, &mut data, black_box(&q), black_box(&qd))[0])
    });
    g.bench_function("gravity", |b| {
        b.iter(|| gravity(&model, &mut data, black_box(&q), None)[0])
    });
    g.bench_function("forward_dynamics", |b| {
        b.iter(|| {
            forward_dynamics(
                &model,
                &mut data,
                black_box(&q),
                black_box(&qd),
                black_box(&tau),
                None,
            )[0]
        })
    });
    g.bench_function("controller_terms", |b| {
        b.iter(|| controller_terms(&model, &mut data, black_box(&q), black_box(&qd)).0[0])
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
