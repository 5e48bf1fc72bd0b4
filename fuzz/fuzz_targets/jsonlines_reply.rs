//! Replies of a JSON-lines arm driver (`langgrasp_core::jsonlines_arm`).
//!
//! A fake driver on 127.0.0.1 answers the bridge with the fuzz input, one
//! line per request (`@ID` in a line becomes the id of the latest request,
//! so replies can match; a line is also sent when no request arrives
//! within 2 ms, so blank or stray lines cannot stall the run). When the
//! input runs out the driver hangs up. The first byte picks the command.
//!
//! Oracles beyond "never panics": whatever the driver answers (including a
//! `hello` with a huge workspace), every `move` the bridge sends is inside
//! the client's workspace box and above its table, at no more than its
//! speed; every `close` is at no more than its force.
#![no_main]

use langgrasp_core::jsonlines_arm::{JsonLinesArm, JsonLinesArmConfig};
use langgrasp_core::nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use langgrasp_core::{ArmBackend, ArmCommand, Grasp, Motion, Workspace};
use libfuzzer_sys::fuzz_target;
use serde_json::Value;
use std::io::{BufRead, BufReader, ErrorKind, Write};
use std::net::{Shutdown, TcpListener};
use std::sync::OnceLock;
use std::time::Duration;

fn listener() -> &'static TcpListener {
    static L: OnceLock<TcpListener> = OnceLock::new();
    L.get_or_init(|| TcpListener::bind("127.0.0.1:0").expect("bind"))
}

fn client_workspace() -> Workspace {
    Workspace::default()
}

/// Checks one request the bridge sent against the client's limits.
fn check_request(line: &str) {
    let ws = client_workspace();
    let Ok(v) = serde_json::from_str::<Value>(line) else {
        panic!("the bridge sent a line that is not JSON: {line}");
    };
    match v.get("op").and_then(Value::as_str) {
        Some("move") => {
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
        Some("close") => {
            let force = v["force_n"].as_f64().expect("force") as f32;
            assert!(
                (0.0..=ws.max_force_n).contains(&force),
                "force over the limit: {line}"
            );
        }
        _ => {}
    }
}

fn serve(lines: Vec<String>) {
    let Ok((stream, _)) = listener().accept() else {
        return;
    };
    let _ = stream.set_read_timeout(Some(Duration::from_millis(2)));
    let mut out = match stream.try_clone() {
        Ok(s) => s,
        Err(_) => return,
    };
    let mut reader = BufReader::new(stream);
    let mut last_id = 0u64;
    let mut buf = String::new();
    for line in lines {
        buf.clear();
        match reader.read_line(&mut buf) {
            Ok(0) => break,
            Ok(_) => {
                check_request(buf.trim_end());
                if let Ok(v) = serde_json::from_str::<Value>(&buf)
                    && let Some(id) = v.get("id").and_then(Value::as_u64)
                {
                    last_id = id;
                }
            }
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {}
            Err(_) => break,
        }
        let reply = line.replace("@ID", &last_id.to_string());
        if out
            .write_all(reply.as_bytes())
            .and_then(|_| out.write_all(b"\n"))
            .is_err()
        {
            break;
        }
    }
    // Check whatever else the bridge sent before hanging up.
    let _ = stream_drain(&mut reader);
    let _ = out.shutdown(Shutdown::Both);
}

fn stream_drain(reader: &mut BufReader<std::net::TcpStream>) -> std::io::Result<()> {
    let mut buf = String::new();
    loop {
        buf.clear();
        if reader.read_line(&mut buf)? == 0 {
            return Ok(());
        }
        check_request(buf.trim_end());
    }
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
    let lines: Vec<String> = text.split('\n').take(64).map(str::to_string).collect();
    let addr = listener().local_addr().expect("addr").to_string();
    let driver = std::thread::spawn(move || serve(lines));
    let mut cfg = JsonLinesArmConfig::tcp(addr);
    cfg.workspace = client_workspace();
    cfg.connect_timeout = Duration::from_millis(300);
    cfg.move_timeout = Duration::from_millis(40);
    cfg.gripper_timeout = Duration::from_millis(40);
    cfg.handover_timeout = Duration::from_millis(40);
    cfg.stop_timeout = Duration::from_millis(40);
    cfg.reply_grace = Duration::from_millis(10);
    if let Ok(arm) = JsonLinesArm::connect(cfg) {
        let eff = arm.workspace();
        let client = client_workspace();
        for i in 0..3 {
            assert!(
                eff.min_m[i] >= client.min_m[i] && eff.max_m[i] <= client.max_m[i],
                "effective box wider than the client's"
            );
        }
        assert!(eff.max_speed_m_s <= client.max_speed_m_s && eff.max_force_n <= client.max_force_n);
        let _ = arm.execute(&command(kind));
        let _ = arm.execute(&command(kind / 5));
        let _ = arm.stop();
    }
    let _ = driver.join();
});
