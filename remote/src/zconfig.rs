//! The Zenoh configurations: the bridge's (a router on `bridge.listen`,
//! with user and password authentication and access control when
//! `bridge.users-file` is set) and a remote client's.

use serde_json::{json, Value};
use stack::config::BridgeConfig;

/// A configuration from its JSON.
fn config(v: &Value) -> anyhow::Result<zenoh::Config> {
    zenoh::Config::from_json5(&v.to_string())
        .map_err(crate::zerr)
        .map_err(|e| e.context("the Zenoh configuration"))
}

/// No multicast or gossip scouting: the bridge is reached at its
/// endpoint, and announces itself to nobody.
fn no_scouting() -> Value {
    json!({ "multicast": { "enabled": false }, "gossip": { "enabled": false } })
}

/// The access-control rules of `b`'s grants: each user may declare
/// subscribers to, and receive, the keys of its `watch` list, and with
/// `reset` query (and be answered by) the reset queryable; everything else
/// is denied, to everyone. The rules write the vehicle's chunk as `*`, so
/// a client can find the vehicle without knowing its id: this router
/// serves one vehicle's keys and connects to no other, so `*` grants
/// nothing beyond them.
pub fn access_control(b: &BridgeConfig) -> Value {
    let (mut rules, mut subjects, mut policies) = (vec![], vec![], vec![]);
    for (i, g) in b.grant.iter().enumerate() {
        let mut ids = vec![];
        if !g.watch.is_empty() {
            let id = format!("watch-{i}");
            rules.push(json!({
                "id": id,
                "permission": "allow",
                "flows": ["ingress", "egress"],
                "messages": ["declare_subscriber", "put"],
                "key_exprs": g.watch.iter().map(|k| format!("railsteer/*/{k}")).collect::<Vec<_>>(),
            }));
            ids.push(id);
        }
        if g.reset {
            let id = format!("reset-{i}");
            rules.push(json!({
                "id": id,
                "permission": "allow",
                "flows": ["ingress", "egress"],
                "messages": ["query", "declare_queryable", "reply"],
                "key_exprs": [format!("railsteer/*/{}", railsteer::remote::RESET_KEY)],
            }));
            ids.push(id);
        }
        if ids.is_empty() {
            continue;
        }
        let subject = format!("user-{i}");
        subjects.push(json!({ "id": subject, "usernames": [g.user] }));
        policies.push(json!({ "rules": ids, "subjects": [subject] }));
    }
    json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    })
}

/// The bridge's configuration.
pub fn bridge(b: &BridgeConfig) -> anyhow::Result<zenoh::Config> {
    let mut v = json!({
        "mode": "router",
        "listen": { "endpoints": [b.listen] },
        "connect": { "endpoints": [] },
        "scouting": no_scouting(),
    });
    if b.has_access_control() {
        let file = std::fs::canonicalize(&b.users_file)
            .map_err(|e| anyhow::anyhow!("bridge.users-file {}: {e}", b.users_file.display()))?;
        v["transport"] = json!({
            "auth": { "usrpwd": { "dictionary_file": file.to_string_lossy() } }
        });
        v["access_control"] = access_control(b);
    }
    config(&v)
}

/// A remote client's configuration: it connects to `endpoint` (and fails
/// at once when it cannot), as `user` with `password` if given.
pub fn client(endpoint: &str, user: Option<(&str, &str)>) -> anyhow::Result<zenoh::Config> {
    let mut v = json!({
        "mode": "client",
        "connect": { "endpoints": [endpoint], "timeout_ms": 3000, "exit_on_failure": true },
        "scouting": no_scouting(),
    });
    if let Some((user, password)) = user {
        v["transport"] = json!({ "auth": { "usrpwd": { "user": user, "password": password } } });
    }
    config(&v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use stack::config::BridgeGrant;

    fn grant(user: &str, watch: &[&str], reset: bool) -> BridgeGrant {
        BridgeGrant {
            user: user.into(),
            watch: watch.iter().map(|w| w.to_string()).collect(),
            reset,
        }
    }

    #[test]
    fn grants_become_rules_for_their_users_only_and_the_rest_is_denied() {
        let b = BridgeConfig {
            users_file: "users".into(),
            grant: vec![
                grant("diag", &["status", "supervisor/**"], false),
                grant("nobody", &[], false),
                grant("ops", &["**"], true),
            ],
            ..BridgeConfig::default()
        };
        let acl = access_control(&b);
        assert_eq!(acl["default_permission"], "deny");
        let rules = acl["rules"].as_array().unwrap();
        assert_eq!(rules.len(), 3, "{acl:#}");
        assert_eq!(
            rules[0]["key_exprs"],
            json!(["railsteer/*/status", "railsteer/*/supervisor/**"])
        );
        assert_eq!(rules[2]["key_exprs"], json!(["railsteer/*/reset"]));
        assert_eq!(
            rules[2]["messages"],
            json!(["query", "declare_queryable", "reply"])
        );
        // A user granted nothing has no policy at all.
        let subjects = acl["subjects"].as_array().unwrap();
        assert_eq!(subjects.len(), 2);
        assert_eq!(subjects[0]["usernames"], json!(["diag"]));
        assert_eq!(subjects[1]["usernames"], json!(["ops"]));
        let policies = acl["policies"].as_array().unwrap();
        assert_eq!(policies[1]["rules"], json!(["watch-2", "reset-2"]));
        // And Zenoh takes it.
        let mut v = json!({ "mode": "router" });
        v["access_control"] = acl;
        config(&v).unwrap();
    }

    #[test]
    fn a_client_config_carries_its_credentials() {
        let c = client("tcp/192.0.2.1:7447", Some(("ops", "secret"))).unwrap();
        let text = format!("{c}");
        assert!(text.contains("192.0.2.1:7447"), "{text}");
        assert!(client("tcp/192.0.2.1:7447", None).is_ok());
    }

    /// A bridge's router with access control on loopback, and clients:
    /// a stranger cannot connect; `diag` (granted `status`) receives the
    /// status and nothing else, and its reset query gets no answer; `ops`
    /// (granted everything) receives every key and its reset is answered.
    #[test]
    fn the_router_lets_each_user_see_and_do_only_what_it_is_granted() {
        use zenoh::Wait as _;
        let dir = tempfile::tempdir().unwrap();
        let users = dir.path().join("users");
        std::fs::write(&users, "diag:d-pw\nops:o-pw\n").unwrap();
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let b = BridgeConfig {
            listen: format!("tcp/127.0.0.1:{port}"),
            vehicle_id: "tram-7".into(),
            users_file: users,
            grant: vec![
                grant("diag", &["status"], false),
                grant("ops", &["**"], true),
            ],
            ..BridgeConfig::default()
        };
        let router = zenoh::open(bridge(&b).unwrap()).wait().unwrap();
        let q = router
            .declare_queryable("railsteer/tram-7/reset")
            .wait()
            .unwrap();
        let answering = std::thread::spawn(move || {
            // Answers every query that reaches it, for a second past the
            // last one.
            let mut answered = 0;
            while let Ok(Some(query)) = q.recv_timeout(std::time::Duration::from_secs(8)) {
                query
                    .reply("railsteer/tram-7/reset", "done")
                    .wait()
                    .unwrap();
                answered += 1;
            }
            answered
        });
        let endpoint = b.listen.clone();
        let open =
            |user: Option<(&str, &str)>| zenoh::open(client(&endpoint, user).unwrap()).wait();
        assert!(open(None).is_err(), "a stranger connected");
        assert!(
            open(Some(("ops", "wrong"))).is_err(),
            "a wrong password connected"
        );
        let diag = open(Some(("diag", "d-pw"))).unwrap();
        let ops = open(Some(("ops", "o-pw"))).unwrap();
        let diag_sub = diag.declare_subscriber("railsteer/*/**").wait().unwrap();
        let diag_status = diag
            .declare_subscriber("railsteer/*/status")
            .wait()
            .unwrap();
        let ops_sub = ops
            .declare_subscriber("railsteer/tram-7/**")
            .wait()
            .unwrap();
        // Until both subscriptions have reached the router.
        let mut got_ops = std::collections::BTreeSet::new();
        let mut got_diag = std::collections::BTreeSet::new();
        for _ in 0..100 {
            for key in ["status", "plant/truth", "supervisor/log"] {
                router
                    .put(format!("railsteer/tram-7/{key}"), "{}")
                    .wait()
                    .unwrap();
            }
            while let Ok(Some(s)) = ops_sub.try_recv() {
                got_ops.insert(s.key_expr().as_str().to_string());
            }
            while let Ok(Some(s)) = diag_sub.try_recv() {
                got_diag.insert(s.key_expr().as_str().to_string());
            }
            while let Ok(Some(s)) = diag_status.try_recv() {
                got_diag.insert(s.key_expr().as_str().to_string());
            }
            if got_ops.len() == 3 && !got_diag.is_empty() {
                break;
            }
            rt_core::exec::clock::sleep_until(rt_core::exec::clock::monotonic_ns() + 50_000_000);
        }
        assert_eq!(got_ops.len(), 3, "ops got {got_ops:?}");
        assert_eq!(
            got_diag.into_iter().collect::<Vec<_>>(),
            vec!["railsteer/tram-7/status".to_string()],
            "diag sees only its grant"
        );
        let answers = |s: &zenoh::Session| {
            let replies = s
                .get("railsteer/*/reset")
                .timeout(std::time::Duration::from_secs(2))
                .wait()
                .unwrap();
            let mut n = 0;
            while let Ok(r) = replies.recv() {
                n += usize::from(r.result().is_ok());
            }
            n
        };
        assert_eq!(answers(&diag), 0, "diag's reset was answered");
        assert_eq!(answers(&ops), 1, "ops's reset was not answered");
        drop((diag, ops));
        router.close().wait().unwrap();
        assert_eq!(
            answering.join().unwrap(),
            1,
            "the queryable saw diag's query"
        );
    }
}
