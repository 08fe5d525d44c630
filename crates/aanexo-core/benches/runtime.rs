//! One tick of the real-time runtime (decode the replies ▸ α-β joint state ▸ controller ▸
//! supervisor ▸ encode the commands ▸ log row) for the paper's four motors at 250 Hz, with the
//! replies of simulated motors. Run: `cargo bench -p aanexo-core --bench runtime`.

use aanexo_core::control::{AanConfig, AanController, SlidingMode, SmcParams, Trajectory};
use aanexo_core::hw::{Frame, Runtime, RuntimeConfig, SimMotors};
use aanexo_core::sim::Plant;
use aanexo_core::{Model, PAPER_MODEL_TOML};
use criterion::{criterion_group, criterion_main, Criterion};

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
    let ctrl = AanController::new(law, traj, None, None, AanConfig::paper()).unwrap();
    let cfg = RuntimeConfig::paper();
    let motors = cfg.motors.clone();
    let mut rt = Runtime::new(ctrl, cfg).unwrap();
    rt.start(&[0.0; 4], &[0.24; 4], &[1.0; 4], 1e6).unwrap();
    let plant = Plant::new(model, vec![], None).unwrap();
    let mut sim = SimMotors::new(plant, motors, &[0.0; 4]).unwrap();
    // Warm up, and keep one tick's replies to feed every benchmarked tick.
    let mut rx: Vec<Frame> = Vec::new();
    for k in 0..500 {
        let t = k as f64 / 250.0;
        let tx = rt.tick(t, &rx, &[], false).to_vec();
        rx.clear();
        for f in &tx {
            rx.extend(sim.handle(t + 3e-4, f));
        }
    }
    // The same replies and time every tick, so the supervisor keeps running (a moving
    // reference with frozen replies would soon be a following error and a stop).
    let t = 500.0 / 250.0;
    c.bench_function("runtime/tick_4_motors_18_frames", |b| {
        b.iter(|| std::hint::black_box(rt.tick(t, &rx, &[], false).len()))
    });
    assert_eq!(rt.row()[2], 1.0, "still running");
}

criterion_group!(benches, bench);
criterion_main!(benches);
