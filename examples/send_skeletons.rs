//! Reference sender for the UDP skeleton feed: streams a track file (the
//! project's CSV or a PRECOG recording) to a fitmirror listener in real
//! time, in the binary datagram of `docs/skeleton-datagram.md` or as JSON
//! lines.
//!
//! ```text
//! cargo run --example send_skeletons -- TRACK [--to 127.0.0.1:7150] [--json]
//!     [--loop] [--speed 1.0] [--frames N]
//! ```
//!
//! Each frame goes out at its recorded time (scaled by `--speed`), with a
//! sequence number counting from 0 and the track's timestamp in
//! microseconds; every joint is sent with its recorded state (NaN joints
//! become not tracked, at the origin).

use std::net::{SocketAddr, UdpSocket};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use fitmirror::hw::udp::{self, MAX_BINARY_LEN};
use fitmirror::hw::{Body, SkeletonFrame};
use fitmirror::skeleton::Track;

struct Args {
    track: PathBuf,
    to: SocketAddr,
    json: bool,
    looping: bool,
    speed: f64,
    frames: Option<u64>,
}

fn parse_args() -> Result<Args, String> {
    let mut it = std::env::args().skip(1);
    let mut a = Args {
        track: PathBuf::new(),
        to: udp::DEFAULT_BIND,
        json: false,
        looping: false,
        speed: 1.0,
        frames: None,
    };
    let mut track = None;
    while let Some(arg) = it.next() {
        let mut value = |name: &str| it.next().ok_or(format!("{name} needs a value"));
        match arg.as_str() {
            "--to" => a.to = value("--to")?.parse().map_err(|e| format!("--to: {e}"))?,
            "--json" => a.json = true,
            "--loop" => a.looping = true,
            "--speed" => {
                a.speed = value("--speed")?
                    .parse()
                    .map_err(|e| format!("--speed: {e}"))?;
                if !(a.speed.is_finite() && a.speed > 0.0) {
                    return Err("--speed must be above 0".into());
                }
            }
            "--frames" => {
                a.frames = Some(
                    value("--frames")?
                        .parse()
                        .map_err(|e| format!("--frames: {e}"))?,
                )
            }
            "-h" | "--help" => {
                return Err("usage: send_skeletons TRACK [--to ADDR] [--json] [--loop] \
                            [--speed X] [--frames N]"
                    .into());
            }
            s if s.starts_with("--") => return Err(format!("unknown option {s}")),
            s => track = Some(PathBuf::from(s)),
        }
    }
    a.track = track.ok_or("missing TRACK")?;
    Ok(a)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let a = match parse_args() {
        Ok(a) => a,
        Err(msg) => {
            eprintln!("send_skeletons: {msg}");
            std::process::exit(1);
        }
    };
    let track = Track::read(&a.track)?;
    if track.is_empty() {
        return Err(format!("{}: no frames", a.track.display()).into());
    }
    let bind: SocketAddr = if a.to.is_ipv4() {
        "0.0.0.0:0".parse()?
    } else {
        "[::]:0".parse()?
    };
    let socket = UdpSocket::bind(bind)?;
    let t0 = track.frames[0].t_ms;
    let pass_ms = track.frames[track.len() - 1].t_ms - t0 + 1000.0 / 30.0;
    let start = Instant::now();
    let mut buf = [0u8; MAX_BINARY_LEN];
    let mut line = String::new();
    let mut seq = 0u64;
    'outer: for pass in 0u64.. {
        for s in &track.frames {
            if a.frames.is_some_and(|n| seq >= n) {
                break 'outer;
            }
            let rel_ms = s.t_ms - t0 + pass as f64 * pass_ms;
            let due = start + Duration::from_secs_f64((rel_ms / 1000.0 / a.speed).max(0.0));
            if let Some(wait) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
            let mut skeleton = *s;
            skeleton.sanitize();
            let mut frame = SkeletonFrame::default();
            frame.push(Body { id: 1, skeleton });
            let t_us = (rel_ms * 1000.0).max(0.0) as u64;
            if a.json {
                line.clear();
                udp::encode_json(&frame, seq, t_us, &mut line);
                socket.send_to(line.as_bytes(), a.to)?;
            } else {
                let n = udp::encode_binary(&frame, seq, t_us, &mut buf)?;
                socket.send_to(&buf[..n], a.to)?;
            }
            seq += 1;
        }
        if !a.looping {
            break;
        }
    }
    eprintln!("sent {seq} frames to {}", a.to);
    Ok(())
}
