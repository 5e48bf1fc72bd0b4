//! Replies of a JSON-lines arm driver (`langgrasp_core::jsonlines_arm`).
//!
//! The driver is in memory (`Transport::InMemory`): the bridge's own
//! line framing, id matching, reply parsing and feedback checks run on the
//! fuzz input exactly as on a child's stdout or a socket, without the
//! socket, the reader thread and the timeouts (the socket and child paths
//! are tested end to end in `crates/langgrasp-core/tests/jsonlines_arm.rs`).
//!
//! Input: the first byte picks three commands (base 5: grasp, grasp,
//! place, handover, open); the rest is the driver's output, one line per
//! call of the driver (at most 64): each request is answered with the next
//! line, and while a request is unanswered (blank line, stale id, partial
//! line) the driver is asked again and sends the next one; `@ID` in a line
//! becomes the id of the latest request. When the lines run out the driver
//! hangs up, so no request ever waits for its timeout.
//!
//! Oracles beyond "never panics": whatever the driver answers (including a
//! `hello` with a huge workspace), the effective workspace is inside the
//! client's; every `move` the bridge sends is inside the client's
//! workspace box and above its table, at no more than its speed; every
//! `close` is at no more than its force; ids increase; a link failure
//! latches the bridge, and a latched bridge sends nothing but `stop`; a
//! place or handover with nothing held sends nothing.
#![no_main]

use langgrasp_core::jsonlines_arm::{
    InMemoryDriver, JsonLinesArm, JsonLinesArmConfig, JsonLinesError, Transport,
};
use langgrasp_core::nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use langgrasp_core::{ArmBackend, ArmCommand, ArmFailure, Error, Grasp, Motion, Workspace};
use libfuzzer_sys::fuzz_target;
use serde_json::Value;
use std::collections::VecDeque;
use std::sync::{Arc, Mutex};
use std::time::Duration;

fn client_workspace() -> Workspace {
    Workspace::default()
}

/// Checks one request the bridge sent against the client's limits; returns
/// its id and op.
fn check_request(line: &[u8]) -> (u64, String) {
    let ws = client_workspace();
    let Ok(v) = serde_json::from_slice::<Value>(line) else {
        panic!(
            "the bridge sent a line that is not JSON: {}",
            String::from_utf8_lossy(line)
        );
    };
    let line = String::from_utf8_lossy(line);
    let id = v["id"].as_u64().expect("request id");
    let op = v["op"].as_str().expect("request op").to_string();
    assert!(v["timeout_ms"].as_u64().is_some(), "no timeout: {line}");
    match op.as_str() {
        "move" => {
            let p = &v["pose"]["position_m"];
            let p = Point3::new(
                p[0].as_f64().expect("x") as f32,
                p[1].as_f64().expect("y") as f32,
                p[2].as_f64().expect("z") as f32,
            );
            assert!(
                ws.check_point("move", &p).is_ok(),
                "bridge moved outside the client workspace: {line}"
            );
            let speed = v["speed_m_s"].as_f64().expect("speed") as f32;
            assert!(
                speed > 0.0 && speed <= ws.max_speed_m_s,
                "speed over the limit: {line}"
            );
        }
        "close" => {
            let force = v["force_n"].as_f64().expect("force") as f32;
            assert!(
                (0.0..=ws.max_force_n).contains(&force),
                "force over the limit: {line}"
            );
        }
        "hello" | "open" | "stop" => {}
        other => panic!("unknown op {other}: {line}"),
    }
    (id, op)
}

fn command(kind: u8) -> ArmCommand {
    let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f32::consts::PI);
    let pose = Isometry3::from_parts(Translation3::new(0.3, 0.0, 0.2), down);
    match kind % 5 {
        0 | 1 => ArmCommand::Grasp {
            grasp: Grasp {
                pose,
                width_m: 0.04,
                depth_m: 0.02,
                height_m: 0.02,
                score: 0.9,
                target: None,
            },
            lift_m: 0.1,
            motion: Motion::default(),
        },
        2 => ArmCommand::Place {
            pose,
            depth_m: 0.02,
            motion: Motion::default(),
        },
        3 => ArmCommand::Handover {
            pose,
            depth_m: 0.02,
            user_position: Point3::new(0.5, 0.5, 0.3),
            motion: Motion::default(),
        },
        _ => ArmCommand::Open,
    }
}

fuzz_target!(|data: &[u8]| {
    let Some((&kind, rest)) = data.split_first() else {
        return;
    };
    let text = String::from_utf8_lossy(rest);
    let mut lines: VecDeque<String> = text.split('\n').take(64).map(str::to_string).collect();
    // (id, op) of every request, in order.
    let sent: Arc<Mutex<Vec<(u64, String)>>> = Arc::default();
    let log = sent.clone();
    let mut last_id = 0u64;
    let driver = InMemoryDriver::new(move |request| {
        if let Some(request) = request {
            let (id, op) = check_request(request);
            let mut log = log.lock().unwrap();
            if let Some((prev, _)) = log.last() {
                assert!(id > *prev, "ids do not increase: {id} after {prev}");
            }
            log.push((id, op));
            last_id = id;
        }
        let mut line = lines.pop_front()?.replace("@ID", &last_id.to_string());
        line.push('\n');
        Some(line.into_bytes())
    });
    let mut cfg = JsonLinesArmConfig::new(Transport::InMemory(driver));
    cfg.workspace = client_workspace();
    // Never waited for (the driver always answers or hangs up); short all
    // the same, so that a bug here shows as a slow unit, not a hang.
    cfg.connect_timeout = Duration::from_millis(50);
    cfg.move_timeout = Duration::from_millis(20);
    cfg.gripper_timeout = Duration::from_millis(20);
    cfg.handover_timeout = Duration::from_millis(20);
    cfg.stop_timeout = Duration::from_millis(20);
    cfg.reply_grace = Duration::from_millis(5);
    let Ok(arm) = JsonLinesArm::connect(cfg) else {
        return;
    };
    let eff = arm.workspace();
    let client = client_workspace();
    for i in 0..3 {
        assert!(
            eff.min_m[i] >= client.min_m[i] && eff.max_m[i] <= client.max_m[i],
            "effective box wider than the client's"
        );
    }
    assert!(eff.table_height_m >= client.table_height_m);
    assert!(eff.min_height_above_table_m >= client.min_height_above_table_m);
    assert!(eff.max_speed_m_s <= client.max_speed_m_s && eff.max_force_n <= client.max_force_n);
    let count = || sent.lock().unwrap().len();
    let mut k = kind;
    for _ in 0..3 {
        let cmd = command(k);
        k /= 5;
        let latched_before = arm.latched().is_some();
        let before = count();
        let result = arm.execute(&cmd);
        let new: Vec<String> = sent.lock().unwrap()[before..]
            .iter()
            .map(|(_, op)| op.clone())
            .collect();
        if latched_before {
            assert!(new.is_empty(), "a latched bridge sent {new:?}");
            assert!(
                matches!(
                    result
                        .as_ref()
                        .err()
                        .and_then(Error::downcast_backend::<JsonLinesError>),
                    Some(JsonLinesError::Latched { .. })
                ),
                "a latched bridge answered {result:?}"
            );
            continue;
        }
        match &result {
            Err(Error::ArmFailed {
                failure: ArmFailure::NothingHeld,
                ..
            }) => {
                assert!(
                    new.is_empty(),
                    "sent {new:?} for a release with nothing held"
                );
            }
            Err(e) => {
                if let Some(link) = e.downcast_backend::<JsonLinesError>() {
                    assert!(arm.latched().is_some(), "not latched after {link}");
                }
            }
            Ok(report) => {
                if matches!(cmd, ArmCommand::Grasp { .. }) {
                    assert!(report.holding.is_some(), "a grasp that held nothing");
                }
            }
        }
    }
    let _ = arm.stop();
});
