//! Helpers for tests judged by pymavlink: find python3 with pymavlink, run the scripts.
#![allow(dead_code)]

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, ChildStdout, Command, Stdio};

/// Set to make a missing pymavlink a failure instead of a skip (CI sets it).
pub const REQUIRE_ENV: &str = "QUADPOSNET_REQUIRE_PYMAVLINK";

/// The script directory of this crate.
pub fn scripts_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scripts")
}

/// `python3` when it can import pymavlink; otherwise prints a skip line (or panics when
/// `QUADPOSNET_REQUIRE_PYMAVLINK` is set) and returns `None`.
pub fn python_with_pymavlink(test: &str) -> Option<String> {
    let py = std::env::var("PYTHON").unwrap_or_else(|_| "python3".into());
    let ok = Command::new(&py)
        .args(["-c", "import pymavlink"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    if ok {
        return Some(py);
    }
    let msg = format!(
        "SKIP {test}: `{py} -c 'import pymavlink'` failed; run the tests through \
         scripts/check.sh (it installs the pinned venv), or put the bin/ of the venv that \
         scripts/setup-test-deps.sh prints first on PATH"
    );
    if std::env::var_os(REQUIRE_ENV).is_some() {
        panic!("{msg} ({REQUIRE_ENV} is set, so this is a failure)");
    }
    eprintln!("{msg}");
    None
}

/// A python script running in the background; killed on drop.
pub struct PyProcess {
    pub child: Child,
    pub stdout: BufReader<ChildStdout>,
}

impl PyProcess {
    /// Start `scripts/<script>` with `args`, stdout piped, stderr inherited.
    pub fn spawn(py: &str, script: &str, args: &[&str]) -> Self {
        let mut child = Command::new(py)
            .arg(scripts_dir().join(script))
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {script}: {e}"));
        let stdout = BufReader::new(child.stdout.take().expect("stdout"));
        Self { child, stdout }
    }

    /// `scripts/fake_fc.py` listening on 127.0.0.1 (a free port), recording to `record`, with
    /// `extra` arguments; and the port it bound.
    pub fn fake_fc_listening(py: &str, record: &str, extra: &[&str]) -> (Self, u16) {
        let mut args = vec!["--listen", "127.0.0.1:0", "--record", record];
        args.extend_from_slice(extra);
        let mut fc = Self::spawn(py, "fake_fc.py", &args);
        let port = fc.read_port();
        (fc, port)
    }

    /// The first stdout line, parsed as JSON `{"port": N}`.
    pub fn read_port(&mut self) -> u16 {
        let mut line = String::new();
        self.stdout.read_line(&mut line).expect("read port line");
        let v: serde_json::Value = serde_json::from_str(line.trim())
            .unwrap_or_else(|e| panic!("bad first line {line:?}: {e}"));
        v["port"].as_u64().expect("port") as u16
    }

    /// Ask the script to stop (SIGTERM) so it writes its final record, and wait.
    pub fn terminate(mut self) {
        let _ = Command::new("kill")
            .arg(self.child.id().to_string())
            .status();
        let _ = self.child.wait();
    }
}

impl Drop for PyProcess {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}
