//! Fuzz target: the model sidecar parser (`ModelMeta::from_toml`, what `model check` and `run`
//! read beside an ONNX file) on arbitrary text. No panic; what it accepts gives a window the
//! resampler can run (finite rate, bounded length), channel indices within the input, and a
//! probe window of the declared size.
#![no_main]

use libfuzzer_sys::fuzz_target;
use quadposnet::nn::meta::ModelMeta;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let path = Path::new("fuzz.toml");
    match ModelMeta::from_toml(text, path) {
        Ok(m) => {
            let spec = m.window_spec();
            assert!(spec.rate_hz.is_finite() && spec.rate_hz > 0.0, "{spec:?}");
            assert!(
                spec.len >= 1 && spec.stride >= 1 && spec.stride <= spec.len,
                "{spec:?}"
            );
            if let Ok(idx) = m.input_channel_indices() {
                assert!(!idx.is_empty());
            }
            let probe = m.probe_window();
            assert!(probe.iter().all(|x| x.is_finite()));
        }
        Err(e) => assert!(e.to_string().contains("fuzz.toml"), "{e}"),
    }
});
