//! Zenoh's access control as the bridge configures it: an authenticated operator reaches the
//! instance's keys and nothing else on the bridge (the bridge's own router, in this process,
//! over loopback TCP).

#![allow(clippy::unwrap_used)] // a test: a panic is the failure

use std::os::unix::fs::PermissionsExt;
use std::time::Duration;

use hubo_remote::{Credentials, Tls, bridge_config, client_config, keys};
use zenoh::Wait;

/// The first reply to a query of `key`, within 2 s.
fn ask(session: &zenoh::Session, key: &str) -> Option<String> {
    let replies = session
        .get(key)
        .timeout(Duration::from_secs(2))
        .wait()
        .unwrap();
    let reply = replies.recv().ok()?;
    let sample = reply.result().ok()?;
    Some(String::from_utf8_lossy(&sample.payload().to_bytes()).into_owned())
}

#[test]
fn an_operator_reaches_the_instance_s_keys_and_nothing_else() {
    let dir = std::env::temp_dir().join(format!("hubo-acl-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let users = dir.join("users");
    std::fs::write(&users, "operator:correct-horse\n").unwrap();
    std::fs::set_permissions(&users, std::fs::Permissions::from_mode(0o600)).unwrap();
    let port = 20_000 + std::process::id() % 20_000;
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let config = bridge_config(
        "acl",
        std::slice::from_ref(&endpoint),
        &users,
        &["operator".into()],
        &Tls::default(),
    )
    .unwrap();
    let router = zenoh::open(config).wait().unwrap();
    // One key of the instance, one of another instance, one outside hubo/ altogether.
    let inside = keys::ping("acl");
    let mut queryables = Vec::new();
    for key in [
        inside.clone(),
        keys::ping("other"),
        "robot/secret".to_owned(),
    ] {
        let answer = key.clone();
        queryables.push(
            router
                .declare_queryable(&key)
                .callback(move |q| {
                    let _ = q.reply(q.key_expr().clone(), answer.clone()).wait();
                })
                .wait()
                .unwrap(),
        );
    }
    let operator = Credentials {
        user: "operator".into(),
        password: "correct-horse".into(),
    };
    let client = zenoh::open(client_config(&endpoint, Some(&operator), &Tls::default()).unwrap())
        .wait()
        .unwrap();
    assert_eq!(ask(&client, &inside).as_deref(), Some(inside.as_str()));
    assert_eq!(ask(&client, &keys::ping("other")), None, "another instance");
    assert_eq!(ask(&client, "robot/secret"), None, "a key outside hubo/");
    // (A session answers about itself under @/<its id>; the bridge's is its own business.)
    let admin = format!("@/{}/**", router.zid());
    assert_eq!(ask(&client, &admin), None, "the bridge's admin space");
    drop(queryables);
    let _ = std::fs::remove_dir_all(dir);
}
