//! `JsonLinesArm` against the reference driver `examples/arm_driver.py`
//! started as a real child process (skipped with a notice when `python3` is
//! missing), and against fake drivers on a 127.0.0.1 TCP listener.

use langgrasp_core::Error;
use langgrasp_core::arm::{ArmBackend, ArmCommand, ArmFailure, Motion, SafetyViolation, Workspace};
use langgrasp_core::grasp::{Grasp, GraspTarget};
use langgrasp_core::jsonlines_arm::{JsonLinesArm, JsonLinesArmConfig, JsonLinesError};
use langgrasp_core::nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use serde_json::{Value, json};
use std::io::{BufRead, BufReader, Write};
use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const DRIVER: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../examples/arm_driver.py");

fn have_python() -> bool {
    let ok = std::process::Command::new("python3")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        eprintln!("NOTICE: python3 not found, skipping the child-process driver test");
    }
    ok
}

/// A fresh log file path for one test.
fn log_path(name: &str) -> PathBuf {
    let p = std::env::temp_dir().join(format!("langgrasp-arm-{}-{name}.jsonl", std::process::id()));
    let _ = std::fs::remove_file(&p);
    p
}

/// The requests the driver logged.
fn logged(path: &Path) -> Vec<Value> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn ops(reqs: &[Value]) -> Vec<String> {
    reqs.iter()
        .map(|r| r["op"].as_str().unwrap().to_string())
        .collect()
}

fn driver_config(log: &Path, extra: &[&str]) -> JsonLinesArmConfig {
    let mut args = vec![
        DRIVER.to_string(),
        "--log".into(),
        log.display().to_string(),
    ];
    args.extend(extra.iter().map(|s| s.to_string()));
    let mut c = JsonLinesArmConfig::command("python3", args);
    c.stop_timeout = Duration::from_millis(500);
    c.reply_grace = Duration::from_millis(200);
    c
}

/// A top-down grasp at `(x, y, z)` on a hammer handle.
fn grasp_at(x: f32, y: f32, z: f32) -> ArmCommand {
    let mut g = Grasp::from_axes(
        Point3::new(x, y, z),
        -Vector3::z(),
        Vector3::x(),
        0.04,
        0.02,
        0.02,
    )
    .unwrap();
    g.target = Some(GraspTarget {
        object: "hammer".into(),
        part: Some("handle".into()),
    });
    ArmCommand::Grasp {
        grasp: g,
        lift_m: 0.1,
        motion: Motion::default(),
    }
}

fn place_at(x: f32, y: f32, z: f32) -> ArmCommand {
    ArmCommand::Place {
        pose: Isometry3::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f32::consts::PI),
        ),
        depth_m: 0.02,
        motion: Motion::default(),
    }
}

fn link_error(e: &Error) -> &JsonLinesError {
    e.downcast_backend::<JsonLinesError>()
        .unwrap_or_else(|| panic!("expected a JsonLinesError, got {e:?}"))
}

#[test]
fn grasp_and_place_against_the_reference_driver() {
    if !have_python() {
        return;
    }
    let log = log_path("cycle");
    let arm = JsonLinesArm::connect(driver_config(&log, &[])).unwrap();
    let info = arm.driver_info().unwrap();
    assert!(info.name.contains("arm_driver.py"));
    assert_eq!(info.max_width_m, Some(0.085));
    // The intersection of the default client workspace and the driver's.
    let ws = arm.workspace();
    assert_eq!(ws.max_m, [0.6, 0.6, 0.9]);
    assert_eq!((ws.max_speed_m_s, ws.max_force_n), (0.2, 30.0));
    assert_eq!(ws.min_height_above_table_m, 0.005);

    let report = arm.execute(&grasp_at(0.3, 0.1, 0.05)).unwrap();
    assert_eq!(report.holding.as_deref(), Some("hammer"));
    assert_eq!(report.gripper_width_m, Some(0.03));
    let report = arm.execute(&place_at(-0.2, 0.3, 0.15)).unwrap();
    assert_eq!(report.holding, None);
    arm.execute(&grasp_at(-0.2, 0.3, 0.05)).unwrap();
    let handover = ArmCommand::Handover {
        pose: Isometry3::from_parts(
            Translation3::new(0.1, -0.4, 0.3),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f32::consts::FRAC_PI_2),
        ),
        depth_m: 0.02,
        user_position: Point3::new(0.1, -0.9, 0.3),
        motion: Motion::default(),
    };
    assert_eq!(arm.execute(&handover).unwrap().holding, None);
    drop(arm);

    let reqs = logged(&log);
    assert_eq!(
        ops(&reqs),
        [
            "hello", "open", "move", "move", "close", "move", // grasp
            "move", "move", "open", "move", // place
            "open", "move", "move", "close", "move", // grasp
            "move", "open", "move", // handover
        ]
    );
    // Ids increase from 1, every request has a timeout.
    for (i, r) in reqs.iter().enumerate() {
        assert_eq!(r["id"], json!(i as u64 + 1));
        assert!(r["timeout_ms"].as_u64().unwrap() > 0);
    }
    assert_eq!(reqs[0]["protocol"], json!(1));
    assert_eq!(reqs[0]["workspace"]["max_force_n"], json!(40.0));
    // Open to the grasp width plus the margin.
    assert!((reqs[1]["width_m"].as_f64().unwrap() - 0.05).abs() < 1e-6);
    // Pre-grasp: backed off 10 cm along the approach (-z), so 10 cm higher.
    let z = |r: &Value| r["pose"]["position_m"][2].as_f64().unwrap();
    assert!((z(&reqs[2]) - 0.15).abs() < 1e-6, "{}", reqs[2]);
    assert!((z(&reqs[3]) - 0.05).abs() < 1e-6);
    assert_eq!(reqs[4]["force_n"], json!(20.0));
    assert!((z(&reqs[5]) - 0.15).abs() < 1e-6, "lift");
    // The quaternion is the grasp's (x = pi about some horizontal axis: w = 0).
    let q = reqs[3]["pose"]["quaternion_xyzw"].as_array().unwrap();
    assert!(q[3].as_f64().unwrap().abs() < 1e-6);
    assert!((z(&reqs[6]) - 0.25).abs() < 1e-6, "pre-place");
    // The handover release waits for the user, with the long timeout.
    assert_eq!(reqs[16]["wait_for_user"], json!(true));
    assert_eq!(reqs[16]["timeout_ms"], json!(60000));
    assert_eq!(reqs[8]["wait_for_user"], json!(false));
    // Retreat 10 cm back along the approach (+x here: approach = x of the base).
    let x = |r: &Value| r["pose"]["position_m"][0].as_f64().unwrap();
    assert!((x(&reqs[17]) - 0.0).abs() < 1e-6, "{}", reqs[17]);
}

#[test]
fn the_reference_driver_also_serves_tcp() {
    if !have_python() {
        return;
    }
    let port = TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let mut child = std::process::Command::new("python3")
        .args([DRIVER, "--listen", &format!("127.0.0.1:{port}")])
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    let arm = loop {
        match JsonLinesArm::connect(JsonLinesArmConfig::tcp(format!("127.0.0.1:{port}"))) {
            Ok(a) => break a,
            Err(e) => {
                assert!(t0.elapsed() < Duration::from_secs(10), "{e}");
                std::thread::sleep(Duration::from_millis(50));
            }
        }
    };
    arm.execute(&grasp_at(0.3, 0.0, 0.05)).unwrap();
    drop(arm);
    // The driver exits when the connection closes.
    let status = child.wait().unwrap();
    assert!(status.success(), "{status}");
}

#[test]
fn a_pose_outside_the_workspace_is_refused_stopped_and_latched() {
    if !have_python() {
        return;
    }
    let log = log_path("outside");
    let arm = JsonLinesArm::connect(driver_config(&log, &[])).unwrap();
    // Inside the client's 0.8 m box, outside the driver's 0.6 m box.
    let far = grasp_at(0.7, 0.0, 0.05);
    assert!(matches!(
        arm.check(&far),
        Err(SafetyViolation::OutsideWorkspace { .. })
    ));
    let err = arm.execute(&far).unwrap_err();
    assert!(
        matches!(err, Error::Safety(SafetyViolation::OutsideWorkspace { .. })),
        "{err:?}"
    );
    assert!(arm.latched().is_some());
    // Latched: the next (safe) command is not sent.
    let err = arm.execute(&grasp_at(0.3, 0.0, 0.05)).unwrap_err();
    assert!(matches!(link_error(&err), JsonLinesError::Latched { .. }));
    assert_eq!(ops(&logged(&log)), ["hello", "stop"]);

    // A grasp whose pre-grasp (10 cm above) leaves the box is refused too.
    arm.reset().unwrap();
    assert!(arm.latched().is_none());
    assert!(matches!(
        arm.execute(&grasp_at(0.3, 0.0, 0.85)),
        Err(Error::Safety(SafetyViolation::OutsideWorkspace { .. }))
    ));
    // Too fast for the driver's limit (0.2 m/s) though within the client's.
    arm.reset().unwrap();
    let ArmCommand::Grasp { grasp, .. } = grasp_at(0.3, 0.0, 0.05) else {
        unreachable!()
    };
    let fast = ArmCommand::Grasp {
        grasp,
        lift_m: 0.1,
        motion: Motion {
            speed_m_s: 0.24,
            force_n: 10.0,
        },
    };
    assert!(matches!(
        arm.execute(&fast),
        Err(Error::Safety(SafetyViolation::Speed { .. }))
    ));
    // After a reset the bridge works again.
    arm.reset().unwrap();
    arm.execute(&grasp_at(0.3, 0.0, 0.05)).unwrap();
    drop(arm);
    let all = ops(&logged(&log));
    assert_eq!(
        all,
        [
            "hello", "stop", // refused far grasp
            "hello", "stop", // refused high grasp
            "hello", "stop", // refused fast grasp
            "hello", "open", "move", "move", "close", "move",
        ]
    );
}

#[test]
fn refusals_need_not_latch() {
    if !have_python() {
        return;
    }
    let log = log_path("nolatch");
    let mut c = driver_config(&log, &[]);
    c.latch_on_refusal = false;
    let arm = JsonLinesArm::connect(c).unwrap();
    assert!(arm.execute(&grasp_at(0.7, 0.0, 0.05)).is_err());
    assert!(arm.latched().is_none());
    arm.execute(&grasp_at(0.3, 0.0, 0.05)).unwrap();
    drop(arm);
    assert_eq!(
        ops(&logged(&log)),
        ["hello", "stop", "open", "move", "move", "close", "move"]
    );
}

#[test]
fn a_crashing_driver_is_a_typed_error_and_nothing_more_is_sent() {
    if !have_python() {
        return;
    }
    let log = log_path("crash");
    // hello and open answered; the first move kills it.
    let arm = JsonLinesArm::connect(driver_config(&log, &["--crash-after", "2"])).unwrap();
    let err = arm.execute(&grasp_at(0.3, 0.0, 0.05)).unwrap_err();
    match link_error(&err) {
        JsonLinesError::Exited {
            op,
            status,
            stderr_tail,
        } => {
            assert_eq!(op, "move");
            assert!(status.as_deref().unwrap_or("").contains('3'), "{status:?}");
            assert!(stderr_tail.contains("simulated crash"), "{stderr_tail}");
        }
        other => panic!("expected Exited, got {other:?}"),
    }
    assert!(arm.latched().is_some());
    let err = arm.execute(&ArmCommand::Open).unwrap_err();
    assert!(matches!(link_error(&err), JsonLinesError::Latched { .. }));
    // The driver is gone: stop cannot be delivered, and says so.
    assert!(arm.stop().is_err());
    assert_eq!(ops(&logged(&log)), ["hello", "open", "move"]);
    // Counted as a driver failure.
    assert_eq!(link_error(&err).to_arm_failure().key(), "driver");
}

#[test]
fn a_hanging_driver_times_out_and_is_told_to_stop() {
    if !have_python() {
        return;
    }
    let log = log_path("hang");
    let mut c = driver_config(&log, &["--hang-after", "3"]);
    c.move_timeout = Duration::from_millis(300);
    let arm = JsonLinesArm::connect(c).unwrap();
    let t0 = Instant::now();
    let err = arm.execute(&grasp_at(0.3, 0.0, 0.05)).unwrap_err();
    let elapsed = t0.elapsed();
    match link_error(&err) {
        JsonLinesError::Timeout { op, id, timeout_ms } => {
            assert_eq!((op.as_str(), *id, *timeout_ms), ("move", 4, 300));
        }
        other => panic!("expected Timeout, got {other:?}"),
    }
    // 300 ms + 200 ms grace, then the stop's 500 ms + 200 ms: well under 5 s.
    assert!(elapsed < Duration::from_secs(5), "{elapsed:?}");
    assert!(elapsed >= Duration::from_millis(500), "{elapsed:?}");
    assert!(matches!(
        link_error(&arm.execute(&ArmCommand::Open).unwrap_err()),
        JsonLinesError::Latched { .. }
    ));
    drop(arm);
    // The grasp stopped at the second move; the stop reached the driver.
    assert_eq!(
        ops(&logged(&log)),
        ["hello", "open", "move", "move", "stop"]
    );
}

#[test]
fn a_garbage_reply_is_malformed() {
    if !have_python() {
        return;
    }
    let log = log_path("garbage");
    let arm = JsonLinesArm::connect(driver_config(&log, &["--garbage-after", "1"])).unwrap();
    let err = arm.execute(&grasp_at(0.3, 0.0, 0.05)).unwrap_err();
    match link_error(&err) {
        JsonLinesError::Malformed { line, .. } => assert!(line.contains("not json")),
        other => panic!("expected Malformed, got {other:?}"),
    }
    assert!(arm.latched().is_some());
    // Only a stop may go out now, and it is answered.
    arm.stop().unwrap();
    assert!(arm.execute(&ArmCommand::Open).is_err());
    drop(arm);
    assert_eq!(ops(&logged(&log)), ["hello", "open", "stop", "stop"]);
}

#[test]
fn a_reply_with_the_wrong_id_is_refused() {
    if !have_python() {
        return;
    }
    let log = log_path("wrongid");
    let arm = JsonLinesArm::connect(driver_config(&log, &["--wrong-id-after", "1"])).unwrap();
    let err = arm.execute(&grasp_at(0.3, 0.0, 0.05)).unwrap_err();
    match link_error(&err) {
        JsonLinesError::WrongId { expected, got } => {
            assert_eq!((expected.as_slice(), *got), (&[2u64][..], 1002));
        }
        other => panic!("expected WrongId, got {other:?}"),
    }
    assert!(arm.latched().is_some());
    drop(arm);
    assert_eq!(ops(&logged(&log)), ["hello", "open", "stop"]);
}

#[test]
fn closing_on_nothing_is_a_missed_target_without_latching() {
    if !have_python() {
        return;
    }
    let log = log_path("missed");
    let arm = JsonLinesArm::connect(driver_config(&log, &["--object-width", "0"])).unwrap();
    let err = arm.execute(&grasp_at(0.3, 0.0, 0.05)).unwrap_err();
    assert!(
        matches!(
            &err,
            Error::ArmFailed {
                failure: ArmFailure::MissedTarget,
                action
            } if action == "grasp"
        ),
        "{err:?}"
    );
    assert!(arm.latched().is_none());
    // Nothing is held: a place is refused without sending anything.
    assert!(matches!(
        arm.execute(&place_at(0.0, 0.3, 0.15)),
        Err(Error::ArmFailed {
            failure: ArmFailure::NothingHeld,
            ..
        })
    ));
    // Still usable.
    arm.execute(&ArmCommand::Open).unwrap();
    drop(arm);
    assert_eq!(
        ops(&logged(&log)),
        ["hello", "open", "move", "move", "close", "stop", "open"]
    );
}

#[test]
fn driver_reported_failures_are_typed() {
    if !have_python() {
        return;
    }
    let log = log_path("collision");
    let arm = JsonLinesArm::connect(driver_config(&log, &["--fail", "move:collision"])).unwrap();
    let err = arm.execute(&grasp_at(0.3, 0.0, 0.05)).unwrap_err();
    assert!(
        matches!(
            &err,
            Error::ArmFailed {
                failure: ArmFailure::Collision { with },
                ..
            } if with == "table"
        ),
        "{err:?}"
    );
    // A collision latches: a person should look at the arm.
    assert!(arm.latched().is_some());
    drop(arm);
    assert_eq!(ops(&logged(&log)), ["hello", "open", "move", "stop"]);

    let log = log_path("unreachable");
    let arm = JsonLinesArm::connect(driver_config(&log, &["--fail", "move:unreachable"])).unwrap();
    assert!(matches!(
        arm.execute(&grasp_at(0.3, 0.0, 0.05)),
        Err(Error::ArmFailed {
            failure: ArmFailure::Unreachable { .. },
            ..
        })
    ));
    assert!(arm.latched().is_none());
}

#[test]
fn a_driver_reporting_excess_force_is_a_protocol_error() {
    if !have_python() {
        return;
    }
    let log = log_path("force");
    let arm = JsonLinesArm::connect(driver_config(&log, &["--force-scale", "2"])).unwrap();
    let err = arm.execute(&grasp_at(0.3, 0.0, 0.05)).unwrap_err();
    assert!(
        matches!(link_error(&err), JsonLinesError::Protocol { op, .. } if op == "close"),
        "{err:?}"
    );
    assert!(arm.latched().is_some());
    drop(arm);
    assert_eq!(
        ops(&logged(&log)),
        ["hello", "open", "move", "move", "close", "stop"]
    );
}

#[test]
fn disjoint_workspaces_and_missing_programs() {
    if !have_python() {
        return;
    }
    let log = log_path("disjoint");
    let ws = json!({
        "min_m": [1.0, 1.0, 0.0], "max_m": [2.0, 2.0, 1.0], "table_height_m": 0.0,
        "min_height_above_table_m": 0.0, "max_speed_m_s": 0.1, "max_force_n": 10.0
    })
    .to_string();
    let err = JsonLinesArm::connect(driver_config(&log, &["--workspace", &ws])).unwrap_err();
    assert!(
        matches!(err, Error::Safety(SafetyViolation::BadWorkspace { .. })),
        "{err:?}"
    );
    let err = JsonLinesArm::connect(JsonLinesArmConfig::command(
        "/nonexistent/langgrasp-driver",
        Vec::<String>::new(),
    ))
    .unwrap_err();
    assert!(matches!(link_error(&err), JsonLinesError::Spawn { .. }));
    // A client workspace that is itself invalid is refused before spawning.
    let mut c = driver_config(&log, &[]);
    c.workspace = Workspace {
        max_speed_m_s: -1.0,
        ..Workspace::default()
    };
    assert!(matches!(
        JsonLinesArm::connect(c),
        Err(Error::Safety(SafetyViolation::BadWorkspace { .. }))
    ));
}

// ---- TCP, with fake drivers written in Rust ----

type Requests = Arc<Mutex<Vec<Value>>>;

/// Starts a one-connection fake driver on 127.0.0.1. `respond` maps each
/// request to the reply lines to write (none: no reply).
fn fake_driver(
    respond: impl Fn(&Value) -> Vec<String> + Send + 'static,
) -> (String, Requests, std::thread::JoinHandle<()>) {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap().to_string();
    let reqs: Requests = Arc::default();
    let seen = reqs.clone();
    let handle = std::thread::spawn(move || {
        let (stream, _) = listener.accept().unwrap();
        let mut w = stream.try_clone().unwrap();
        for line in BufReader::new(stream).lines() {
            let Ok(line) = line else { break };
            let req: Value = serde_json::from_str(&line).unwrap();
            seen.lock().unwrap().push(req.clone());
            for out in respond(&req) {
                if w.write_all(format!("{out}\n").as_bytes()).is_err() {
                    return;
                }
            }
        }
    });
    (addr, reqs, handle)
}

fn hello_reply(req: &Value) -> String {
    json!({
        "id": req["id"], "ok": true, "protocol": 1, "driver": "fake",
        "workspace": Workspace::default(), "max_width_m": 0.1
    })
    .to_string()
}

/// A well-behaved fake: echoes poses, closes at 25 mm.
fn good(req: &Value) -> Vec<String> {
    let id = &req["id"];
    vec![match req["op"].as_str().unwrap() {
        "hello" => hello_reply(req),
        "move" => json!({"id": id, "ok": true, "pose": req["pose"]}).to_string(),
        "close" => {
            json!({"id": id, "ok": true, "width_m": 0.025, "force_n": 19.0, "contact": true})
                .to_string()
        }
        _ => json!({"id": id, "ok": true}).to_string(),
    }]
}

#[test]
fn tcp_session() {
    let (addr, reqs, handle) = fake_driver(good);
    let mut c = JsonLinesArmConfig::tcp(addr);
    c.stop_timeout = Duration::from_millis(300);
    let arm = JsonLinesArm::connect(c).unwrap();
    assert_eq!(arm.driver_info().unwrap().name, "fake");
    let r = arm.execute(&grasp_at(0.2, -0.1, 0.04)).unwrap();
    assert_eq!(r.gripper_width_m, Some(0.025));
    assert!(r.message.contains("25.0 mm"), "{}", r.message);
    arm.stop().unwrap();
    arm.execute(&ArmCommand::Stop).unwrap();
    drop(arm);
    handle.join().unwrap();
    assert_eq!(
        ops(&reqs.lock().unwrap()),
        [
            "hello", "open", "move", "move", "close", "move", "stop", "stop"
        ]
    );
}

#[test]
fn tcp_driver_closing_the_connection() {
    // Answers hello, then hangs up on the first request.
    let (addr, _reqs, handle) = fake_driver(|req| {
        if req["op"] == "hello" {
            vec![hello_reply(req)]
        } else {
            panic!("hang up")
        }
    });
    let arm = JsonLinesArm::connect(JsonLinesArmConfig::tcp(addr)).unwrap();
    let err = arm.execute(&ArmCommand::Open).unwrap_err();
    assert!(
        matches!(link_error(&err), JsonLinesError::Exited { op, .. } if op == "open"),
        "{err:?}"
    );
    assert!(arm.latched().is_some());
    assert!(handle.join().is_err(), "the fake panicked to hang up");
}

#[test]
fn tcp_stop_from_another_thread_is_matched_by_id() {
    // The move is answered late, the stop at once: the replies arrive out
    // of order and are matched by id.
    let held: Arc<Mutex<Option<Value>>> = Arc::default();
    let held2 = held.clone();
    let (addr, reqs, _h) = fake_driver(move |req| match req["op"].as_str().unwrap() {
        "move" => {
            *held2.lock().unwrap() = Some(req.clone());
            vec![]
        }
        "stop" => {
            let mut out = vec![json!({"id": req["id"], "ok": true}).to_string()];
            if let Some(m) = held2.lock().unwrap().take() {
                out.push(
                    json!({"id": m["id"], "ok": false,
                           "error": {"kind": "unreachable", "reason": "stopped"}})
                    .to_string(),
                );
            }
            out
        }
        _ => good(req),
    });
    let arm = Arc::new(JsonLinesArm::connect(JsonLinesArmConfig::tcp(addr)).unwrap());
    let a2 = arm.clone();
    let worker = std::thread::spawn(move || a2.execute(&grasp_at(0.2, 0.0, 0.05)));
    // Wait until the move is in flight, then stop.
    let t0 = Instant::now();
    while held.lock().unwrap().is_none() {
        assert!(t0.elapsed() < Duration::from_secs(5));
        std::thread::sleep(Duration::from_millis(5));
    }
    arm.stop().unwrap();
    let res = worker.join().unwrap();
    assert!(
        matches!(
            res,
            Err(Error::ArmFailed {
                failure: ArmFailure::Unreachable { ref reason },
                ..
            }) if reason == "stopped"
        ),
        "{res:?}"
    );
    assert!(arm.latched().is_none());
    let ops = ops(&reqs.lock().unwrap());
    // The stop from the other thread, then the bridge's own stop after the
    // failed move; nothing else of the grasp.
    assert_eq!(ops, ["hello", "open", "move", "stop", "stop"]);
}

#[test]
fn tcp_reached_pose_far_from_the_command_is_a_protocol_error() {
    let (addr, reqs, _h) = fake_driver(|req| {
        if req["op"] == "move" {
            let mut pose = req["pose"].clone();
            pose["position_m"][0] = json!(pose["position_m"][0].as_f64().unwrap() + 0.02);
            vec![json!({"id": req["id"], "ok": true, "pose": pose}).to_string()]
        } else {
            good(req)
        }
    });
    let arm = JsonLinesArm::connect(JsonLinesArmConfig::tcp(addr)).unwrap();
    let err = arm.execute(&grasp_at(0.2, 0.0, 0.05)).unwrap_err();
    assert!(
        matches!(link_error(&err), JsonLinesError::Protocol { reason, .. } if reason.contains("20.0 mm")),
        "{err:?}"
    );
    assert_eq!(
        ops(&reqs.lock().unwrap()),
        ["hello", "open", "move", "stop"]
    );
}

#[test]
fn tcp_bad_hello_and_refused_connection() {
    let (addr, _r, _h) = fake_driver(|req| {
        vec![
            json!({"id": req["id"], "ok": true, "protocol": 2, "workspace": Workspace::default()})
                .to_string(),
        ]
    });
    let err = JsonLinesArm::connect(JsonLinesArmConfig::tcp(addr)).unwrap_err();
    assert!(
        matches!(link_error(&err), JsonLinesError::Protocol { op, .. } if op == "hello"),
        "{err:?}"
    );
    // Unknown failure kinds and replies without `ok` are protocol errors.
    let (addr, _r, _h) = fake_driver(|req| {
        if req["op"] == "hello" {
            vec![hello_reply(req)]
        } else {
            vec![json!({"id": req["id"], "ok": false, "error": {"kind": "gremlins"}}).to_string()]
        }
    });
    let arm = JsonLinesArm::connect(JsonLinesArmConfig::tcp(addr)).unwrap();
    let err = arm.execute(&ArmCommand::Open).unwrap_err();
    assert!(
        matches!(link_error(&err), JsonLinesError::Protocol { .. }),
        "{err:?}"
    );

    let port = {
        let l = TcpListener::bind("127.0.0.1:0").unwrap();
        l.local_addr().unwrap().port()
    };
    let err =
        JsonLinesArm::connect(JsonLinesArmConfig::tcp(format!("127.0.0.1:{port}"))).unwrap_err();
    assert!(
        matches!(link_error(&err), JsonLinesError::Connect { .. }),
        "{err:?}"
    );
    // A hello that never comes back times out.
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap().to_string();
    let _silent = std::thread::spawn(move || {
        let (s, _) = listener.accept().unwrap();
        std::thread::sleep(Duration::from_secs(3));
        drop::<TcpStream>(s);
    });
    let mut c = JsonLinesArmConfig::tcp(addr);
    c.connect_timeout = Duration::from_millis(200);
    let err = JsonLinesArm::connect(c).unwrap_err();
    assert!(
        matches!(link_error(&err), JsonLinesError::Timeout { op, .. } if op == "hello"),
        "{err:?}"
    );
}
