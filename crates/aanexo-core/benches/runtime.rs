//! One tick of the real-time runtime (decode the replies ▸ α-β joint state ▸ controller ▸
//! supervisor ▸ encode the commands ▸ output guard ▸ log row) for the paper's four motors at 250 Hz, with the
//! replies of simulated motors, on a moving arm. Run: `cargo bench -p aanexo-core --bench runtime`.

use aanexo_core::control::{AanController, SlidingMode, SmcParams, Trajectory};
use aanexo_core::hw::{Frame, Runtime, RuntimeConfig, SimMotors};
use aanexo_core::sim::Plant;
use aanexo_core::{Model, PAPER_MODEL_TOML};
use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};

fn bench(c: &mut Criterion) {
    let model = Model::from_toml_str(PAPER_MODEL_TOML).unwrap();
    let params = SmcParams {
        theta: vec![2.0; 4],
        ..SmcParams::paper()
    };
    let z = vec![0.0; 4];
    let up = vec![0.0, 0.0, 0.0, 120f64.to_radians()];
    let traj = Trajectory::new(&[z.clone(), up, z], &[0.24; 4], &[1.0; 4], 0.0, 50).unwrap();
    let law = SlidingMode::new(model.clone(), params).unwrap();
    let ctrl = AanController::new(law, traj, vec![], vec![], vec![15.0; 4], 0.05).unwrap();
    let cfg = RuntimeConfig::paper();
    let motors = cfg.motors.clone();
    let mut rt = Runtime::new(ctrl, cfg).unwrap();
    rt.start(&[0.0; 4], &[0.24; 4], &[1.0; 4], 1e6).unwrap();
    let plant = Plant::new(model, vec![], vec![]).unwrap();
    let mut sim = SimMotors::new(plant, motors, &[0.0; 4]).unwrap();
    assert!(aanexo_core::hw::lockstep::arm(&mut rt, &mut sim).is_empty());
    // Record a second of a moving session (the elbow at 0.24 rad/s) after a warm-up: each tick's
    // time and the replies it read. The benchmark replays them into a copy of the runtime as it
    // was at the start of the second, so every benchmarked tick sees a moving arm.
    let mut rx: Vec<Frame> = Vec::new();
    let mut start = None;
    let mut ticks: Vec<(f64, Vec<Frame>)> = Vec::new();
    for k in 0..1250 {
        let t = k as f64 / 250.0;
        if k == 1000 {
            start = Some(rt.clone());
        }
        if k >= 1000 {
            ticks.push((t, rx.clone()));
        }
        let tx = rt.tick(t, &rx, &[], &[], false).to_vec();
        rx.clear();
        for f in &tx {
            rx.extend(sim.handle(t + 3e-4, f));
        }
    }
    let start = start.unwrap();
    let mut g = c.benchmark_group("runtime");
    g.throughput(Throughput::Elements(ticks.len() as u64));
    g.bench_function("tick_4_motors_moving", |b| {
        b.iter_batched(
            || start.clone(),
            |mut rt| {
                for (t, rx) in &ticks {
                    std::hint::black_box(rt.tick(*t, rx, &[], &[], false).len());
                }
                assert_eq!(rt.state(), aanexo_core::hw::State::Run, "still running");
            },
            BatchSize::SmallInput,
        )
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
