//! How often rapier allocates inside the sim backend's `read`: counts heap allocations over 100
//! control periods (1000 physics steps) after 100 periods of warm-up, standing at home.
//!
//!     cargo run --release -p hubo-sim --example alloc_count

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use hubo_drivers::{Backend, Command, Measured};
use hubo_model::{JointTable, Robot, Scene};
use hubo_sim::{SimBackend, SimConfig};

struct Counting;
static COUNT: AtomicU64 = AtomicU64::new(0);
static ON: AtomicBool = AtomicBool::new(false);

// SAFETY: forwards to the system allocator; counting does not touch the memory.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if ON.load(Ordering::Relaxed) {
            COUNT.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn main() {
    let table = JointTable::drchubo();
    let cfg = SimConfig::default();
    let steps_per_period = (0.01 / cfg.dt).round() as u64;
    let mut sim = SimBackend::new(&Robot::drchubo(), &table, &Scene::default(), cfg).expect("sim");
    let mut m = Measured::default();
    sim.start(&mut m).expect("start");
    let cmd = Command::for_table(&table, &m.position);
    sim.write(&cmd).expect("write");
    for _ in 0..100 {
        sim.read(0.01, &mut m).expect("read");
    }
    ON.store(true, Ordering::Relaxed);
    for _ in 0..100 {
        sim.read(0.01, &mut m).expect("read");
    }
    ON.store(false, Ordering::Relaxed);
    let n = COUNT.load(Ordering::Relaxed);
    println!(
        "{n} allocations in 100 control periods = {:.1} per physics step",
        n as f64 / (100 * steps_per_period) as f64
    );
}
