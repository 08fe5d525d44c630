//! The per-sample sEMG effort path: checks, band-pass (5th-order Butterworth 20–150 Hz at
//! 2 kHz, five biquads), sliding RMS, adaptive maximum, effort.
//! Run: `cargo bench -p aanexo-core --bench emg`.

use aanexo_core::emg::{EffortConfig, MuscleEffort};
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use std::hint::black_box;

/// scipy.signal.butter(5, [20, 150], 'bandpass', fs=2000, output='sos')
const SOS: [[f64; 6]; 5] = [
    [
        0.0001955724710574047,
        0.0003911449421148094,
        0.0001955724710574047,
        1.0,
        -1.4397314093353615,
        0.5683720243984693,
    ],
    [1.0, 2.0, 1.0, 1.0, -1.614635597893644, 0.8057068744864406],
    [1.0, 0.0, -1.0, 1.0, -1.6320628962127062, 0.6568772224012795],
    [1.0, -2.0, 1.0, 1.0, -1.8986803038887068, 0.9037416729929362],
    [1.0, -2.0, 1.0, 1.0, -1.965795751909269, 0.969806065936891],
];

fn bench(c: &mut Criterion) {
    let n = 180_000; // 90 s at 2 kHz
    let x: Vec<f64> = (0..n)
        .map(|k| {
            let v = (k as u64)
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((v >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        })
        .collect();
    let mut p = MuscleEffort::new(EffortConfig::new(2000.0), &SOS).unwrap();
    let mut g = c.benchmark_group("emg");
    g.throughput(Throughput::Elements(n as u64));
    g.bench_function("effort_per_sample_90s_2kHz", |b| {
        b.iter(|| {
            p.reset();
            let mut acc = 0.0;
            for &v in &x {
                acc += p.push(black_box(v), None).alpha;
            }
            acc
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
