//! Fuzz target: the configuration parser (`Config::from_toml`: TOML, then range checks) on
//! arbitrary text. No panic; a refusal names the file; what is accepted converts to engine
//! settings and writes back (`to_toml`) to text that parses to the same configuration.
#![no_main]

use libfuzzer_sys::fuzz_target;
use quadposnet::config::Config;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let path = Path::new("fuzz.toml");
    match Config::from_toml(text, path) {
        Ok(cfg) => {
            let _ = cfg.engine_config();
            let again = Config::from_toml(&cfg.to_toml(), path)
                .unwrap_or_else(|e| panic!("accepted, written back, refused: {e}"));
            assert_eq!(again, cfg);
        }
        Err(e) => assert!(e.to_string().contains("fuzz.toml"), "{e}"),
    }
});
