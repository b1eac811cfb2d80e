//! Our URDF loads in the standard URDF parser (urdfdom's `check_urdf`, installed by
//! scripts/setup.sh), not only in ours.

use std::process::Command;

#[test]
fn drchubo_urdf_passes_check_urdf() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../model/data/drchubo.urdf");
    let out = Command::new("check_urdf")
        .arg(path)
        .output()
        .expect("check_urdf missing: run scripts/setup.sh");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "check_urdf failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("root Link: pelvis"), "{stdout}");
}
