//! The systemd units (issue 7): `systemd-analyze verify` exits 0 and prints nothing on stderr
//! (it only warns on unknown keys), and hubod.service's offline security exposure is ≤ 4.0.
//! systemd need not run; scripts/setup.sh installs the tool.

#![allow(clippy::unwrap_used)] // helpers of a test crate: a panic is the failed test

use std::process::Command;

/// The unit, with its binaries pointed at this build (verify checks that they exist).
fn unit_here(name: &str, dir: &std::path::Path) -> std::path::PathBuf {
    let text = std::fs::read_to_string(
        concat!(env!("CARGO_MANIFEST_DIR"), "/../systemd/").to_owned() + name,
    )
    .unwrap();
    let bin_dir = hubo_tests::bin("hubod").parent().unwrap().to_path_buf();
    let path = dir.join(name);
    std::fs::write(
        &path,
        text.replace("/usr/local/bin/", &format!("{}/", bin_dir.display())),
    )
    .unwrap();
    path
}

#[test]
fn the_units_verify_cleanly_and_hubod_is_well_confined() {
    let dir = std::env::temp_dir().join(format!("units-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for name in [
        "hubod.service",
        "hubo-stability.service",
        "hubo-bridge.service",
    ] {
        let path = unit_here(name, &dir);
        let out = Command::new("systemd-analyze")
            .arg("verify")
            .arg(&path)
            .current_dir(&dir)
            .output()
            .expect("systemd-analyze (apt-get install systemd)");
        assert!(
            out.status.success() && out.stderr.is_empty(),
            "{name}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let out = Command::new("systemd-analyze")
            .args(["security", "--offline=yes"])
            .arg(&path)
            .current_dir(&dir)
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&out.stdout).into_owned()
            + &String::from_utf8_lossy(&out.stderr);
        let exposure: f64 = text
            .lines()
            .find_map(|l| l.split("Overall exposure level for ").nth(1))
            .and_then(|r| r.split(": ").nth(1))
            .and_then(|v| v.split_whitespace().next())
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("{name}: no exposure level in:\n{text}"));
        eprintln!("{name}: exposure {exposure}");
        assert!(
            exposure <= 4.0,
            "{name}: exposure {exposure} > 4.0:\n{text}"
        );
    }
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn only_the_bridge_may_use_the_network() {
    let unit = |name: &str| {
        std::fs::read_to_string(
            concat!(env!("CARGO_MANIFEST_DIR"), "/../systemd/").to_owned() + name,
        )
        .unwrap()
    };
    for name in ["hubod.service", "hubo-stability.service"] {
        let text = unit(name);
        assert!(text.contains("\nIPAddressDeny=any\n"), "{name}");
        assert!(!text.contains("AF_INET"), "{name}");
    }
    let bridge = unit("hubo-bridge.service");
    assert!(!bridge.lines().any(|l| l.starts_with("IPAddressDeny")));
    assert!(bridge.contains("\nRestrictAddressFamilies=AF_UNIX AF_INET AF_INET6 AF_NETLINK\n"));
    assert!(bridge.contains("--users /etc/hubo/bridge-users"));
}

#[test]
fn install_copies_units_and_config_and_never_overwrites_a_changed_config() {
    let root = std::env::temp_dir().join(format!("hubo-root-{}", std::process::id()));
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../systemd/install.sh");
    // This build's binaries (the script takes target/release by default).
    let bin = hubo_tests::bin("hubod").parent().unwrap().to_path_buf();
    let run = || {
        let out = Command::new("bash")
            .args([
                script,
                "--root",
                root.to_str().unwrap(),
                "--bin",
                bin.to_str().unwrap(),
            ])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    assert!(run().contains("wrote"));
    for f in [
        "etc/systemd/system/hubod.service",
        "etc/systemd/system/hubo-stability.service",
        "usr/local/bin/hubod",
        "usr/local/bin/hubo-bridge",
        "etc/systemd/system/hubo-bridge.service",
        "etc/tmpfiles.d/hubo.conf",
    ] {
        assert!(root.join(f).exists(), "{f}");
    }
    // The bridge's users: the owner's alone, one operator with a random password, kept after.
    use std::os::unix::fs::PermissionsExt;
    let users = root.join("etc/hubo/bridge-users");
    let mode = std::fs::metadata(&users).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode, 0o600, "bridge-users mode {mode:o}");
    let first = std::fs::read_to_string(&users).unwrap();
    let password = first
        .lines()
        .find_map(|l| l.strip_prefix("operator:"))
        .unwrap_or_else(|| panic!("no operator in {first}"));
    assert!(password.len() >= 20, "password {password:?}");
    let conf = root.join("etc/hubo/hubod.toml");
    assert!(run().contains("unchanged"));
    assert_eq!(std::fs::read_to_string(&users).unwrap(), first);
    std::fs::write(&conf, "period_s = 0.005\n").unwrap();
    assert!(run().contains("was changed: kept it"));
    assert_eq!(
        std::fs::read_to_string(&conf).unwrap(),
        "period_s = 0.005\n"
    );
    assert!(root.join("etc/hubo/hubod.toml.new").exists());
    let _ = std::fs::remove_dir_all(root);
}
