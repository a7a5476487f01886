//! Every key of the shipped configuration and of a committed model sidecar, set in turn to each
//! of a list of hostile values (NaN, ±∞, huge, negative, u64::MAX, 0, wrong types): parsing
//! never panics; what is accepted converts to engine settings without wrapping and runs the
//! engine (and a window resampler at the sidecar's rate) for a few seconds of input without a
//! panic or a hang; what is refused names the file and the key.

use std::path::Path;

use quadposnet::config::Config;
use quadposnet::engine::regressor::WindowSpec;
use quadposnet::engine::types::{ImuSample, ImuSource, Input};
use quadposnet::engine::window::Windower;
use quadposnet::engine::Engine;
use quadposnet::nn::meta::ModelMeta;

const HOSTILE: &[&str] = &[
    "nan",
    "inf",
    "-inf",
    "1e308",
    "-1e308",
    "-1",
    "0",
    "1",
    "18446744073709551615",
    "18446744073709552",
    "9223372036854775807",
    "-9223372036854775808",
    "255",
    "256",
    "\"\"",
    "\"x\"",
    "true",
    "[]",
];

/// `(line index, key)` of every `key = value` line.
fn keys(text: &str) -> Vec<(usize, String)> {
    text.lines()
        .enumerate()
        .filter_map(|(i, l)| {
            let l = l.trim();
            if l.starts_with('#') || l.starts_with('[') {
                return None;
            }
            let (k, _) = l.split_once('=')?;
            Some((i, k.trim().to_string()))
        })
        .collect()
}

fn with_value(text: &str, line: usize, key: &str, value: &str) -> String {
    text.lines()
        .enumerate()
        .map(|(i, l)| {
            if i == line {
                format!("{key} = {value}")
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
}

fn imu(t_us: u64) -> Input {
    Input::Imu(ImuSample {
        sensor_t_us: t_us,
        acc_frd_mps2: [0.1, 0.0, -9.8],
        gyro_frd_rps: [0.0, 0.0, 0.01],
        source: ImuSource::RawImu,
    })
}

#[test]
fn every_config_key_with_every_hostile_value() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("config/default.toml")).unwrap();
    let ks = keys(&text);
    assert!(ks.len() > 60, "{}", ks.len());
    let (mut accepted, mut refused) = (0, 0);
    let mut out = Vec::new();
    for (line, key) in &ks {
        for v in HOSTILE {
            let t = with_value(&text, *line, key, v);
            match Config::from_toml(&t, Path::new("hostile.toml")) {
                Ok(cfg) => {
                    accepted += 1;
                    let e = cfg.engine_config();
                    assert!(e.vision_period_us > 0, "{key} = {v}");
                    let mut engine = Engine::new(e, None);
                    let t0 = 1_700_000_000_000_000u64;
                    for k in 0..200u64 {
                        engine.step(t0 + k * 5_000, &imu(1_000_000 + k * 5_000), &mut out);
                        if k % 20 == 0 {
                            engine.step(t0 + k * 5_000, &Input::Tick, &mut out);
                        }
                        out.clear();
                    }
                }
                Err(e) => {
                    refused += 1;
                    let s = e.to_string();
                    assert!(s.starts_with("hostile.toml"), "{key} = {v}: {s}");
                    assert!(s.contains(key.as_str()), "{key} = {v}: {s}");
                }
            }
        }
    }
    eprintln!("{accepted} accepted, {refused} refused");
    assert!(accepted > 0 && refused > accepted);
}

#[test]
fn every_sidecar_key_with_every_hostile_value() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let onnx = root.join("models/cf-sh-s0.onnx");
    let text = std::fs::read_to_string(onnx.with_extension("toml")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("m.onnx");
    // the sidecar is what is judged; the model file only has to exist
    std::fs::write(&f, b"").unwrap();
    let ks = keys(&text);
    assert!(ks.len() > 10, "{}", ks.len());
    let (mut accepted, mut refused) = (0, 0);
    for (line, key) in &ks {
        for v in HOSTILE {
            std::fs::write(f.with_extension("toml"), with_value(&text, *line, key, v)).unwrap();
            match ModelMeta::load_for(&f) {
                Ok(m) => {
                    accepted += 1;
                    // the windower at whatever was accepted: bounded work per sample
                    let spec: WindowSpec = m.window_spec();
                    let mut w = Windower::new(spec, 100_000);
                    for k in 0..300u64 {
                        let before = w.stats().grid_samples;
                        if let Input::Imu(s) = imu(1_000_000 + k * 5_000) {
                            w.push(&s);
                        }
                        let n = w.stats().grid_samples - before;
                        assert!(n <= spec.len as u64 + 1, "{key} = {v}: {n} grid points");
                    }
                }
                Err(e) => {
                    refused += 1;
                    assert!(e.to_string().contains("m.toml"), "{key} = {v}: {e}");
                }
            }
        }
    }
    eprintln!("{accepted} accepted, {refused} refused");
    assert!(accepted > 0 && refused > accepted);
}
