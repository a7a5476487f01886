//! End-to-end live benchmark: a fake flight controller on 127.0.0.1 drives a daemon process
//! (ours, or the pymavlink baseline) and measures IMU-sample-to-VPE latency, the daemon's CPU
//! and peak RSS, plus the raw loopback UDP round trip as the same-run baseline.
//!
//! ```sh
//! cargo run --release --example bench_live -- --label ours --seconds 60 -- \
//!     target/release/quadposnet run --link udpin:127.0.0.1:{port} --model models/d3-mh-s0.onnx --no-record
//! ```
//!
//! `{port}` in the command is replaced by a free UDP port on 127.0.0.1 the daemon must listen
//! on (it replies to the sender, as an autopilot link does). The fake FC streams RAW_IMU at
//! 200 Hz, ATTITUDE 50 Hz, LOCAL_POSITION_NED 30 Hz, GPS_RAW_INT 5 Hz and HEARTBEAT 1 Hz (as
//! ArduCopter, system 1), acknowledges COMMAND_LONGs, and receives VISION_POSITION_ESTIMATE.
//!
//! Latency, per VPE received during the measured window:
//! * `rx`: FC receive time − the VPE's `usec` (the daemon's receive stamp of the input that
//!   triggered it, UNIX µs, same clock) — the daemon's own path, stamp to wire;
//! * `send`: FC receive time − the FC send time (stamped just before `send_to`) of the newest
//!   frame sent at or before that stamp (the triggering frame; a frame sent back-to-back with
//!   it could be chosen instead, which can only make this smaller by that spacing) — the full
//!   IMU-sample-to-VPE path.
//!
//! The FC receive time is the kernel's receive stamp of the VPE datagram (`SO_TIMESTAMPNS`):
//! when it reached the FC's socket. The receiver thread's own clock reading after `recvmsg`
//! returns is kept beside it (`lat_send_user_*`, `fc_wake_*` = user − kernel stamp): on a
//! loaded machine that thread waits for a core like any other, up to tens of ms, which a real
//! autopilot's UART does not — it is the fake FC's delay, not the daemon's. (Stamping in the
//! thread was this harness's first method; its p99 came out at the same 20 ms for our daemon
//! and the pymavlink one.)
//!
//! CPU % = Δ(utime + stime) of the daemon process over the measured wall time (all threads,
//! `/proc/PID/stat`); wake-ups = Δ(voluntary + involuntary context switches) of all its
//! threads per second (`/proc/PID/task/*/status`); peak RSS = `VmHWM` of `/proc/PID/status`
//! at the end (whole run, including model load). `--dump FILE` writes every VPE's stamps as
//! CSV. Prints one JSON object on stdout.

use std::net::{SocketAddr, UdpSocket};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use mavlink::dialects::ardupilotmega::*;
use quadposnet::mav::frame::{encode_v2, FrameDecoder, FrameEvent};

fn unix_us() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_micros() as u64)
        .unwrap_or(0)
}

/// Command-line options.
struct Opts {
    label: String,
    measure_s: f64,
    warmup_s: f64,
    rtt_samples: usize,
    log_path: Option<String>,
    dump_path: Option<String>,
    cmd: Vec<String>,
}

fn parse_args() -> Opts {
    let mut o = Opts {
        label: "daemon".into(),
        measure_s: 60.0,
        warmup_s: 5.0,
        rtt_samples: 1000,
        log_path: None,
        dump_path: None,
        cmd: Vec::new(),
    };
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        match a.as_str() {
            "--label" => o.label = it.next().expect("--label NAME"),
            "--seconds" => {
                o.measure_s = it.next().and_then(|s| s.parse().ok()).expect("--seconds S")
            }
            "--warmup" => o.warmup_s = it.next().and_then(|s| s.parse().ok()).expect("--warmup S"),
            "--rtt-samples" => {
                o.rtt_samples = it
                    .next()
                    .and_then(|s| s.parse().ok())
                    .expect("--rtt-samples N")
            }
            "--log" => o.log_path = it.next(),
            "--dump" => o.dump_path = it.next(),
            "--" => {
                o.cmd = it.by_ref().collect();
            }
            other => panic!("unknown argument {other:?} (see the module docs)"),
        }
    }
    o
}

/// Percentile by nearest rank of sorted `v` (µs).
fn pct(v: &[f64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let k = ((p / 100.0) * v.len() as f64).ceil() as usize;
    v[k.clamp(1, v.len()) - 1]
}

/// Raw loopback UDP round trips (40-byte datagrams, echo thread), paced at 200 Hz like the IMU.
fn udp_rtt_us(samples: usize) -> Vec<f64> {
    let echo = UdpSocket::bind("127.0.0.1:0").expect("bind echo");
    let echo_addr = echo.local_addr().unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let stop2 = stop.clone();
    echo.set_read_timeout(Some(Duration::from_millis(100)))
        .unwrap();
    let th = std::thread::spawn(move || {
        let mut buf = [0u8; 256];
        while !stop2.load(Ordering::Relaxed) {
            if let Ok((n, from)) = echo.recv_from(&mut buf) {
                let _ = echo.send_to(&buf[..n], from);
            }
        }
    });
    let c = UdpSocket::bind("127.0.0.1:0").unwrap();
    c.set_read_timeout(Some(Duration::from_millis(500)))
        .unwrap();
    let msg = [0x5au8; 40];
    let mut buf = [0u8; 256];
    let mut out = Vec::with_capacity(samples);
    let start = Instant::now();
    for k in 0..samples + 50 {
        let due = start + Duration::from_micros(5_000 * k as u64);
        if let Some(d) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(d);
        }
        let t0 = Instant::now();
        c.send_to(&msg, echo_addr).unwrap();
        if c.recv_from(&mut buf).is_ok() && k >= 50 {
            out.push(t0.elapsed().as_secs_f64() * 1e6);
        }
    }
    stop.store(true, Ordering::Relaxed);
    let _ = th.join();
    out
}

/// Ask the kernel to stamp every datagram `sock` receives (`SO_TIMESTAMPNS`, UNIX time).
fn enable_rx_timestamps(sock: &UdpSocket) -> bool {
    use std::os::fd::AsRawFd;
    let on: libc::c_int = 1;
    // SAFETY: a valid socket fd and a c_int option value of the size given
    unsafe {
        libc::setsockopt(
            sock.as_raw_fd(),
            libc::SOL_SOCKET,
            libc::SO_TIMESTAMPNS,
            &on as *const libc::c_int as *const libc::c_void,
            std::mem::size_of::<libc::c_int>() as libc::socklen_t,
        ) == 0
    }
}

/// `recv_from` plus the kernel's receive stamp of the datagram (UNIX µs), when it has one:
/// the moment the datagram reached this socket, before this thread was scheduled to read it.
fn recv_stamped(sock: &UdpSocket, buf: &mut [u8]) -> Option<(usize, SocketAddr, Option<u64>)> {
    use std::os::fd::AsRawFd;
    // SAFETY: msghdr points at live buffers of the sizes given; the kernel fills at most
    // those; control messages are walked with the CMSG_* macros within msg_controllen
    unsafe {
        let mut name: libc::sockaddr_in = std::mem::zeroed();
        let mut iov = libc::iovec {
            iov_base: buf.as_mut_ptr() as *mut libc::c_void,
            iov_len: buf.len(),
        };
        let mut control = [0u64; 16];
        let mut msg: libc::msghdr = std::mem::zeroed();
        msg.msg_name = &mut name as *mut libc::sockaddr_in as *mut libc::c_void;
        msg.msg_namelen = std::mem::size_of::<libc::sockaddr_in>() as libc::socklen_t;
        msg.msg_iov = &mut iov;
        msg.msg_iovlen = 1;
        msg.msg_control = control.as_mut_ptr() as *mut libc::c_void;
        msg.msg_controllen = std::mem::size_of_val(&control) as _;
        let n = libc::recvmsg(sock.as_raw_fd(), &mut msg, 0);
        if n < 0 {
            return None;
        }
        let mut stamp = None;
        let mut c = libc::CMSG_FIRSTHDR(&msg);
        while !c.is_null() {
            if (*c).cmsg_level == libc::SOL_SOCKET && (*c).cmsg_type == libc::SCM_TIMESTAMPNS {
                let ts = std::ptr::read_unaligned(libc::CMSG_DATA(c) as *const libc::timespec);
                stamp = Some(ts.tv_sec as u64 * 1_000_000 + ts.tv_nsec as u64 / 1000);
            }
            c = libc::CMSG_NXTHDR(&msg, c);
        }
        let from = SocketAddr::from((
            std::net::Ipv4Addr::from(u32::from_be(name.sin_addr.s_addr)),
            u16::from_be(name.sin_port),
        ));
        Some((n as usize, from, stamp))
    }
}

/// Context switches of a process so far, all threads (voluntary + involuntary): its wake-ups.
fn ctx_switches(pid: u32) -> Option<u64> {
    let mut total = 0;
    for t in std::fs::read_dir(format!("/proc/{pid}/task")).ok()? {
        let s = std::fs::read_to_string(t.ok()?.path().join("status")).ok()?;
        for l in s.lines() {
            if l.starts_with("voluntary_ctxt_switches:")
                || l.starts_with("nonvoluntary_ctxt_switches:")
            {
                total += l.split_whitespace().nth(1)?.parse::<u64>().ok()?;
            }
        }
    }
    Some(total)
}

/// Threads of a process.
fn threads(pid: u32) -> Option<usize> {
    Some(std::fs::read_dir(format!("/proc/{pid}/task")).ok()?.count())
}

/// utime + stime of a process, seconds (all threads).
fn cpu_s(pid: u32) -> Option<f64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let rest = &s[s.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / clk_tck())
}

fn clk_tck() -> f64 {
    Command::new("getconf")
        .arg("CLK_TCK")
        .output()
        .ok()
        .and_then(|o| String::from_utf8(o.stdout).ok())
        .and_then(|s| s.trim().parse().ok())
        .unwrap_or(100.0)
}

/// A `/proc/PID/status` field in kB.
fn status_kb(pid: u32, key: &str) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    s.lines()
        .find(|l| l.starts_with(key))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()
}

fn stop_child(child: &mut Child) {
    let _ = Command::new("kill")
        .arg("-TERM")
        .arg(child.id().to_string())
        .status();
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(5) {
        if let Ok(Some(_)) = child.try_wait() {
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = child.kill();
    let _ = child.wait();
}

/// The streams, in wire units, at a gentle hover with a deterministic wobble.
struct Fc {
    seq: u8,
    t_boot: Instant,
}

impl Fc {
    fn frame(&mut self, msg: &MavMessage) -> Vec<u8> {
        self.seq = self.seq.wrapping_add(1);
        encode_v2(1, 1, self.seq, msg)
    }
    fn boot_us(&self) -> u64 {
        self.t_boot.elapsed().as_micros() as u64
    }
    fn raw_imu(&mut self) -> Vec<u8> {
        let t = self.boot_us();
        let w = (t as f64 * 1e-6 * 2.0 * std::f64::consts::PI * 0.5).sin();
        let m = MavMessage::RAW_IMU(RAW_IMU_DATA {
            time_usec: t,
            xacc: (20.0 * w) as i16,
            yacc: (-10.0 * w) as i16,
            zacc: -1000 + (30.0 * w) as i16,
            xgyro: (15.0 * w) as i16,
            ygyro: (-8.0 * w) as i16,
            zgyro: 3,
            ..Default::default()
        });
        self.frame(&m)
    }
    fn attitude(&mut self) -> Vec<u8> {
        let m = MavMessage::ATTITUDE(ATTITUDE_DATA {
            time_boot_ms: (self.boot_us() / 1000) as u32,
            roll: 0.01,
            pitch: -0.02,
            yaw: 1.2,
            ..Default::default()
        });
        self.frame(&m)
    }
    fn local_position(&mut self) -> Vec<u8> {
        let t_s = self.boot_us() as f64 * 1e-6;
        let m = MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
            time_boot_ms: (t_s * 1000.0) as u32,
            x: (0.5 * (t_s * 0.5).sin()) as f32,
            y: 0.2,
            z: -10.0,
            vx: (0.25 * (t_s * 0.5).cos()) as f32,
            ..Default::default()
        });
        self.frame(&m)
    }
    fn gps(&mut self) -> Vec<u8> {
        let m = MavMessage::GPS_RAW_INT(GPS_RAW_INT_DATA {
            time_usec: self.boot_us(),
            fix_type: GpsFixType::GPS_FIX_TYPE_3D_FIX,
            lat: 473_977_420,
            lon: 85_455_940,
            alt: 488_000,
            eph: 80,
            epv: 120,
            vel: 10,
            cog: 9000,
            satellites_visible: 16,
            h_acc: 400,
            v_acc: 600,
            ..Default::default()
        });
        self.frame(&m)
    }
    fn heartbeat(&mut self) -> Vec<u8> {
        let m = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            system_status: MavState::MAV_STATE_STANDBY,
            mavlink_version: 3,
        });
        self.frame(&m)
    }
}

fn main() {
    let o = parse_args();
    assert!(!o.cmd.is_empty(), "give the daemon command after --");

    // same-run baseline first, with nothing else of ours running
    let mut rtt = udp_rtt_us(o.rtt_samples);
    rtt.sort_by(|a, b| a.total_cmp(b));

    let port = UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let daemon: SocketAddr = format!("127.0.0.1:{port}").parse().unwrap();
    let cmd: Vec<String> = o
        .cmd
        .iter()
        .map(|a| a.replace("{port}", &port.to_string()))
        .collect();
    let log = match &o.log_path {
        Some(p) => Stdio::from(std::fs::File::create(p).expect("create --log")),
        None => Stdio::null(),
    };
    let mut child = Command::new(&cmd[0])
        .args(&cmd[1..])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(log)
        .spawn()
        .unwrap_or_else(|e| panic!("cannot start {:?}: {e}", cmd[0]));
    let pid = child.id();

    let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
    sock.set_read_timeout(Some(Duration::from_millis(50)))
        .unwrap();
    let kernel_stamps = enable_rx_timestamps(&sock);
    let stop = Arc::new(AtomicBool::new(false));
    let measuring = Arc::new(AtomicBool::new(false));
    let sends: Arc<Mutex<Vec<u64>>> = Arc::new(Mutex::new(Vec::with_capacity(40_000)));
    let imu_sent = Arc::new(std::sync::atomic::AtomicU64::new(0));

    // receiver: VPE stamps, COMMAND_ACKs
    let rx = {
        let sock = sock.try_clone().unwrap();
        let stop = stop.clone();
        let measuring = measuring.clone();
        std::thread::spawn(move || {
            let mut dec = FrameDecoder::default();
            let mut buf = vec![0u8; 65_536];
            // (kernel arrival stamp, this thread's stamp, the VPE's usec)
            let mut vpe: Vec<(u64, u64, u64)> = Vec::new();
            let (mut vpe_all, mut cmds, mut other) = (0u64, 0u64, 0u64);
            let mut ack_seq = 0u8;
            while !stop.load(Ordering::Relaxed) {
                let Some((n, from, t_kernel_us)) = recv_stamped(&sock, &mut buf) else {
                    continue;
                };
                let t_user_us = unix_us();
                let t_rx_us = t_kernel_us.unwrap_or(t_user_us);
                dec.push_bounded(&buf[..n]);
                while let Some(ev) = dec.next_event() {
                    let FrameEvent::Frame(f) = ev else { continue };
                    match f.decode() {
                        Ok(MavMessage::VISION_POSITION_ESTIMATE(v)) => {
                            vpe_all += 1;
                            if measuring.load(Ordering::Relaxed) {
                                vpe.push((t_rx_us, t_user_us, v.usec));
                            }
                        }
                        Ok(MavMessage::COMMAND_LONG(c)) => {
                            cmds += 1;
                            ack_seq = ack_seq.wrapping_add(1);
                            let ack = MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
                                command: c.command,
                                result: MavResult::MAV_RESULT_ACCEPTED,
                                target_system: f.system_id,
                                target_component: f.component_id,
                                ..Default::default()
                            });
                            let _ = sock.send_to(&encode_v2(1, 1, ack_seq, &ack), from);
                        }
                        _ => other += 1,
                    }
                }
            }
            (vpe, vpe_all, cmds, other)
        })
    };

    // sender: 200 Hz slots; RAW_IMU at the slot start, the slower streams mid-slot
    let tx = {
        let sock = sock.try_clone().unwrap();
        let stop = stop.clone();
        let measuring = measuring.clone();
        let sends = sends.clone();
        let imu_sent = imu_sent.clone();
        std::thread::spawn(move || {
            let mut fc = Fc {
                seq: 0,
                t_boot: Instant::now(),
            };
            let slot_us = 5_000u64;
            let start = Instant::now();
            let mut k: u64 = 0;
            // stamped just before the send: a daemon that preempts us between send and stamp
            // would otherwise stamp the frame before we do, and the latency would be
            // attributed to the previous frame
            let send = |frame: Vec<u8>, log: bool| {
                let t_us = unix_us();
                let _ = sock.send_to(&frame, daemon);
                if log {
                    sends.lock().unwrap().push(t_us);
                }
            };
            while !stop.load(Ordering::Relaxed) {
                let due = start + Duration::from_micros(k * slot_us);
                if let Some(d) = due.checked_duration_since(Instant::now()) {
                    std::thread::sleep(d);
                }
                let log = measuring.load(Ordering::Relaxed);
                let f = fc.raw_imu();
                send(f, log);
                imu_sent.fetch_add(1, Ordering::Relaxed);
                let mid = due + Duration::from_micros(slot_us / 2);
                let mut mids = Vec::new();
                if k.is_multiple_of(4) {
                    mids.push(fc.attitude());
                }
                if k == 0 || (k * 30) / 200 != ((k - 1) * 30) / 200 {
                    mids.push(fc.local_position());
                }
                if k.is_multiple_of(40) {
                    mids.push(fc.gps());
                }
                if k.is_multiple_of(200) {
                    mids.push(fc.heartbeat());
                }
                if !mids.is_empty() {
                    if let Some(d) = mid.checked_duration_since(Instant::now()) {
                        std::thread::sleep(d);
                    }
                    for f in mids {
                        send(f, log);
                    }
                }
                k += 1;
            }
        })
    };

    std::thread::sleep(Duration::from_secs_f64(o.warmup_s));
    let alive = matches!(child.try_wait(), Ok(None));
    measuring.store(true, Ordering::Relaxed);
    let imu0 = imu_sent.load(Ordering::Relaxed);
    let cpu0 = cpu_s(pid);
    let cs0 = ctx_switches(pid);
    let t0 = Instant::now();
    std::thread::sleep(Duration::from_secs_f64(o.measure_s));
    let cpu1 = cpu_s(pid);
    let cs1 = ctx_switches(pid);
    let n_threads = threads(pid);
    let wall_s = t0.elapsed().as_secs_f64();
    measuring.store(false, Ordering::Relaxed);
    let imu_n = imu_sent.load(Ordering::Relaxed) - imu0;
    let hwm_kb = status_kb(pid, "VmHWM:");
    let rss_kb = status_kb(pid, "VmRSS:");
    std::thread::sleep(Duration::from_millis(100));
    stop.store(true, Ordering::Relaxed);
    let _ = tx.join();
    let (vpe, vpe_all, cmds, other) = rx.join().unwrap();
    stop_child(&mut child);

    let mut sends = sends.lock().unwrap().clone();
    sends.sort_unstable();
    let mut lat_rx: Vec<f64> = Vec::new();
    let mut lat_send: Vec<f64> = Vec::new();
    // the same from the FC receiver thread's own stamp (includes its wake-up delay)
    let mut lat_send_user: Vec<f64> = Vec::new();
    let mut fc_wake: Vec<f64> = Vec::new();
    let mut dump = String::new();
    for &(t_rx, t_user, usec) in &vpe {
        lat_rx.push(t_rx as f64 - usec as f64);
        fc_wake.push(t_user as f64 - t_rx as f64);
        let i = sends.partition_point(|&s| s <= usec);
        let sent = (i > 0).then(|| sends[i - 1]);
        if let Some(s) = sent {
            lat_send.push(t_rx as f64 - s as f64);
            lat_send_user.push(t_user as f64 - s as f64);
        }
        if o.dump_path.is_some() {
            dump.push_str(&format!(
                "{t_rx},{t_user},{usec},{}\n",
                sent.map(|s| s.to_string()).unwrap_or_default()
            ));
        }
    }
    if let Some(p) = &o.dump_path {
        std::fs::write(
            p,
            format!("fc_rx_kernel_us,fc_rx_user_us,vpe_usec,fc_send_us\n{dump}"),
        )
        .expect("write --dump");
    }
    lat_rx.sort_by(|a, b| a.total_cmp(b));
    lat_send.sort_by(|a, b| a.total_cmp(b));
    lat_send_user.sort_by(|a, b| a.total_cmp(b));
    fc_wake.sort_by(|a, b| a.total_cmp(b));
    let cs_per_s = match (cs0, cs1) {
        (Some(a), Some(b)) => (b - a) as f64 / wall_s,
        _ => f64::NAN,
    };
    let cpu_pct = match (cpu0, cpu1) {
        (Some(a), Some(b)) => 100.0 * (b - a) / wall_s,
        _ => f64::NAN,
    };
    let j = |x: f64| {
        if x.is_finite() {
            format!("{x:.1}")
        } else {
            "null".into()
        }
    };
    let le_1ms_frac =
        lat_send.iter().filter(|&&v| v <= 1000.0).count() as f64 / lat_send.len().max(1) as f64;
    println!(
        "{{\"label\":\"{}\",\"alive_after_warmup\":{},\"wall_s\":{:.2},\"imu_sent\":{},\"imu_rate_hz\":{:.1},\"vpe\":{},\"vpe_total\":{},\"vpe_rate_hz\":{:.2},\"commands_acked\":{},\"other_frames\":{},\
\"lat_rx_p50_us\":{},\"lat_rx_p99_us\":{},\"lat_rx_max_us\":{},\"lat_send_p50_us\":{},\"lat_send_p90_us\":{},\"lat_send_p99_us\":{},\"lat_send_max_us\":{},\"lat_send_le_1ms_frac\":{:.4},\
\"kernel_rx_stamps\":{},\"lat_send_user_p99_us\":{},\"fc_wake_p50_us\":{},\"fc_wake_p99_us\":{},\"fc_wake_max_us\":{},\
\"rtt_samples\":{},\"rtt_p50_us\":{},\"rtt_p99_us\":{},\"cpu_pct\":{},\"ctx_switches_per_s\":{},\"threads\":{},\"vmhwm_kb\":{},\"vmrss_kb\":{}}}",
        o.label,
        alive,
        wall_s,
        imu_n,
        imu_n as f64 / wall_s,
        vpe.len(),
        vpe_all,
        vpe.len() as f64 / wall_s,
        cmds,
        other,
        j(pct(&lat_rx, 50.0)),
        j(pct(&lat_rx, 99.0)),
        j(lat_rx.last().copied().unwrap_or(f64::NAN)),
        j(pct(&lat_send, 50.0)),
        j(pct(&lat_send, 90.0)),
        j(pct(&lat_send, 99.0)),
        j(lat_send.last().copied().unwrap_or(f64::NAN)),
        le_1ms_frac,
        kernel_stamps,
        j(pct(&lat_send_user, 99.0)),
        j(pct(&fc_wake, 50.0)),
        j(pct(&fc_wake, 99.0)),
        j(fc_wake.last().copied().unwrap_or(f64::NAN)),
        rtt.len(),
        j(pct(&rtt, 50.0)),
        j(pct(&rtt, 99.0)),
        j(cpu_pct),
        j(cs_per_s),
        n_threads.map(|v| v.to_string()).unwrap_or("null".into()),
        hwm_kb.map(|v| v.to_string()).unwrap_or("null".into()),
        rss_kb.map(|v| v.to_string()).unwrap_or("null".into()),
    );
}
