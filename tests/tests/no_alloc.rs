//! The loop allocates nothing: a counting global allocator over 1000+ cycles of the real loop,
//! with the real iceoryx2 channels, while a client streams references (good and bad) and sends
//! e-stop / release and board commands through the command relay, and starts walks (the walker
//! runs in the loop until an e-stop aborts it).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

use hubo_drivers::KinematicBackend;
use hubo_ipc::wire::{
    ALL_JOINTS, CommandCode, CommandRequest, CommandStatus, RefFrame, RefKind, RefMode, walk_args,
};
use hubo_ipc::{Endpoint, Instance, slot_of};
use hubo_model::JointTable;
use hubod::Daemon;
use hubod::config::{ClockMode, Config};
use hubod::logq::LogQueue;

#[global_allocator]
static ALLOC: hubo_tests::alloc::Counting = hubo_tests::alloc::Counting;

#[test]
fn loop_allocates_nothing_over_1000_cycles() {
    let instance = format!("tnoalloc{}", std::process::id());
    let cfg = Config {
        instance: instance.clone(),
        period_s: 0.001,
        clock: ClockMode::Realtime,
        ..Config::default()
    };
    let table = JointTable::drchubo();
    let log = LogQueue::new(1024);
    let mut daemon = Daemon::new(
        &cfg,
        table.clone(),
        Box::new(KinematicBackend::new(&table)),
        &hubo_model::Scene::default(),
        log.clone(),
        &hubo_tests::bin("hubod"),
    )
    .unwrap();

    // A client in another thread: streams references (some of them bad, so that the refusal and
    // logging paths run too), a set-point, and e-stop / release commands.
    let stop = Arc::new(AtomicBool::new(false));
    let sent = Arc::new(AtomicU64::new(0));
    let walks = Arc::new(AtomicU64::new(0));
    let client = {
        let (stop, sent, walks, instance) =
            (stop.clone(), sent.clone(), walks.clone(), instance.clone());
        std::thread::spawn(move || {
            let ep = Endpoint::new(&Instance::new(&instance).unwrap(), "client").unwrap();
            let mut tx = ep.ref_sender().unwrap();
            let mut cmd = ep.command_client().unwrap();
            let reb = slot_of("REB").unwrap();
            let mut i = 0u64;
            while !stop.load(Ordering::Relaxed) {
                let mut f = RefFrame::empty(if i.is_multiple_of(2) {
                    RefKind::Stream
                } else {
                    RefKind::Setpoint
                });
                let v = match i % 5 {
                    0 => f64::NAN,
                    1 => 1e9,
                    _ => -1.0 + 0.5 * (i as f64 * 0.01).sin(),
                };
                f.set(reb, v, RefMode::Direct);
                tx.send(&f).unwrap();
                if i % 100 == 50 {
                    let code = if (i / 100).is_multiple_of(2) {
                        CommandCode::EStop
                    } else {
                        CommandCode::Release
                    };
                    cmd.call(
                        CommandRequest::new(0, code, ALL_JOINTS),
                        Duration::from_secs(2),
                    )
                    .unwrap();
                }
                if i % 200 == 160 {
                    // A walk, while released: the walker plans and drives the legs in the loop
                    // until the next e-stop aborts it (at i % 200 == 50).
                    let mut w = CommandRequest::new(0, CommandCode::Walk, ALL_JOINTS);
                    w.args[walk_args::STEPS] = 20.0;
                    w.args[walk_args::LENGTH] = 0.1;
                    w.args[walk_args::PERIOD] = 0.5;
                    w.args[walk_args::LIFT] = 0.04;
                    let reply = cmd.call(w, Duration::from_secs(2)).unwrap();
                    walks.fetch_add(
                        u64::from(reply.status() == Some(CommandStatus::Ok)),
                        Ordering::Relaxed,
                    );
                }
                if i % 100 == 75 {
                    // A board command: decided in the update stage, answered in the write stage
                    // (the kinematic robot has no boards, so it refuses).
                    cmd.call(
                        CommandRequest::new(0, CommandCode::CtrlOff, ALL_JOINTS),
                        Duration::from_secs(2),
                    )
                    .unwrap();
                }
                sent.fetch_add(1, Ordering::Relaxed);
                i += 1;
                std::thread::sleep(Duration::from_micros(500));
            }
        })
    };
    // Let the client connect, and run a few cycles so lazy one-time set-up happens before counting.
    std::thread::sleep(Duration::from_millis(200));
    let never = AtomicBool::new(false);
    daemon.run(&never, Some(50), None);
    log.drain();

    assert!(hubo_tests::alloc::installed());
    let walks_before = walks.load(Ordering::Relaxed);
    let ((), counts) = hubo_tests::alloc::count(|| daemon.run(&never, Some(1500), None));

    stop.store(true, Ordering::Relaxed);
    client.join().unwrap();
    log.drain();
    assert!(
        sent.load(Ordering::Relaxed) > 1000,
        "the client barely sent anything"
    );
    assert!(
        walks.load(Ordering::Relaxed) > walks_before,
        "no walk was started while the loop was counted"
    );
    assert_eq!(
        counts,
        hubo_tests::alloc::Counts::default(),
        "the loop allocated or freed in 1500 cycles"
    );
}
