//! The simulator's models stay pure: no clocks, sockets, files, threads or tokio in the vehicle, IMU, autopilot, RNG and lock-step modules (time is an input, randomness is seeded).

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
    for f in [
        "vehicle.rs",
        "imu.rs",
        "autopilot.rs",
        "rng.rs",
        "lockstep.rs",
        "mod.rs",
    ] {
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
