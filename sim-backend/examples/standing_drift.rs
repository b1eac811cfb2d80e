//! How much the simulated robot creeps and turns while standing at home, straight on the backend
//! (no daemon): prints yaw, pelvis position and the feet's vertical force once a simulated second.
//!
//!     cargo run --release -p hubo-sim --example standing_drift -- [SECONDS] [LEG_GAIN] [ITERATIONS]

use hubo_drivers::{Backend, Command, Measured};
use hubo_model::{JointTable, Robot, Scene};
use hubo_sim::{SimBackend, SimConfig};

fn main() {
    let args: Vec<f64> = std::env::args()
        .skip(1)
        .map(|a| a.parse().expect("a number"))
        .collect();
    let seconds = args.first().copied().unwrap_or(10.0);
    let mut cfg = SimConfig::default();
    if let Some(g) = args.get(1) {
        cfg.motor_gain_legs = *g;
    }
    if let Some(i) = args.get(2) {
        cfg.solver_iterations = *i as usize;
    }
    let table = JointTable::drchubo();
    let mut sim = SimBackend::new(&Robot::drchubo(), &table, &Scene::default(), cfg).expect("sim");
    let mut m = Measured::default();
    sim.start(&mut m).expect("start");
    let cmd = Command::for_table(&table, &m.position);
    sim.write(&cmd).expect("write");
    let t0 = std::time::Instant::now();
    let periods = (seconds * 100.0) as usize;
    for k in 1..=periods {
        sim.read(0.01, &mut m).expect("read");
        if k % 100 == 0 {
            let [x, y, z, w] = m.base.orientation;
            let yaw = (2.0 * (w * z + x * y))
                .atan2(1.0 - 2.0 * (y * y + z * z))
                .to_degrees();
            let p = m.base.position;
            let fz = m.ft[2].force[2] + m.ft[3].force[2];
            println!(
                "t {:5.1} s  yaw {yaw:+8.4} deg  pelvis [{:+.4} {:+.4} {:.4}]  feet Fz {fz:7.1} N",
                k as f64 / 100.0,
                p[0],
                p[1],
                p[2]
            );
        }
    }
    eprintln!("{:.2}x real time", seconds / t0.elapsed().as_secs_f64());
}
