//! The simulator's models and the feeder stay pure: no clocks, sockets, files, threads or tokio in the vehicle, IMU, autopilot, RNG and lock-step modules or in `src/feed/` (time is an input, randomness is seeded).

#[test]
fn sim_models_use_no_clocks_sockets_or_files() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src/sim");
    let banned = [
        "std::net",
        "std::fs",
        "Instant::",
        "SystemTime",
        "std::thread",
        "tokio",
        "thread_rng",
        "rand::",
    ];
    let mut files: Vec<String> = ["vehicle.rs", "imu.rs", "rng.rs", "lockstep.rs", "mod.rs"]
        .map(String::from)
        .to_vec();
    // the autopilot model, every file of it
    for e in std::fs::read_dir(root.join("autopilot")).unwrap() {
        let name = e.unwrap().file_name().to_string_lossy().into_owned();
        files.push(format!("autopilot/{name}"));
    }
    assert!(files.len() >= 9, "{files:?}");
    for f in &files {
        let text = std::fs::read_to_string(root.join(f)).unwrap();
        for (i, line) in text.lines().enumerate() {
            let code = line.split("//").next().unwrap_or("");
            for b in banned {
                assert!(
                    !code.contains(b),
                    "src/sim/{f}:{}: `{b}` in a pure model",
                    i + 1
                );
            }
        }
    }
}

/// The feeder every mode goes through is sans-IO: no clocks, sockets, files, threads or tokio
/// (live mode passes its clock in; replay passes record time).
#[test]
fn the_feeder_uses_no_clocks_sockets_or_files() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src/feed");
    let banned = [
        "std::net",
        "std::fs",
        "std::io",
        "Instant",
        "SystemTime",
        "std::thread",
        "tokio",
        "unix_time_us",
    ];
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    let texts: Vec<String> = files
        .iter()
        .map(|p| std::fs::read_to_string(p).unwrap())
        .collect();
    assert!(
        texts.iter().any(|t| t.contains("pub struct Feeder")),
        "{} moved?",
        dir.display()
    );
    for (path, text) in files.iter().zip(&texts) {
        for (i, line) in text.lines().enumerate() {
            let code = line.split("//").next().unwrap_or("");
            for b in banned {
                assert!(
                    !code.contains(b),
                    "{}:{}: `{b}` in the feeder",
                    path.display(),
                    i + 1
                );
            }
        }
    }
}
