//! Packaging checks that are fast and need no root or network: the systemd unit's keys, the Pi
//! configuration, the TOML snippets in the guides, and a staging run of `scripts/install-pi.sh`
//! into a temporary directory. `scripts/check-packaging.sh` adds shellcheck and
//! `systemd-analyze verify`/`security` on top.

use quadposnet::config::Config;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A systemd unit: section -> key -> every value given (keys may repeat).
type Unit = BTreeMap<String, BTreeMap<String, Vec<String>>>;

fn parse_unit(text: &str) -> Unit {
    let mut unit = Unit::new();
    let mut section = String::new();
    for raw in text.lines() {
        let line = raw.trim();
        if line.is_empty() || line.starts_with('#') || line.starts_with(';') {
            continue;
        }
        if let Some(s) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            section = s.to_string();
            continue;
        }
        let (k, v) = line
            .split_once('=')
            .unwrap_or_else(|| panic!("unit line without '=': {line}"));
        assert!(!section.is_empty(), "key before any section: {line}");
        unit.entry(section.clone())
            .or_default()
            .entry(k.trim().to_string())
            .or_default()
            .push(v.trim().to_string());
    }
    unit
}

fn unit() -> Unit {
    let text = std::fs::read_to_string(repo().join("packaging/quadposnet.service")).unwrap();
    parse_unit(&text)
}

fn one<'a>(u: &'a Unit, section: &str, key: &str) -> &'a str {
    let v = u
        .get(section)
        .and_then(|s| s.get(key))
        .unwrap_or_else(|| panic!("[{section}] {key}= missing"));
    assert_eq!(v.len(), 1, "[{section}] {key}= given {} times", v.len());
    &v[0]
}

fn words(u: &Unit, section: &str, key: &str) -> Vec<String> {
    u.get(section)
        .and_then(|s| s.get(key))
        .map(|vs| {
            vs.iter()
                .flat_map(|v| v.split_whitespace())
                .map(String::from)
                .collect()
        })
        .unwrap_or_default()
}

/// systemd time span in seconds ("1s", "500ms", "2", "1min").
fn span_s(v: &str) -> f64 {
    let (num, scale) = if let Some(n) = v.strip_suffix("ms") {
        (n, 1e-3)
    } else if let Some(n) = v.strip_suffix("min") {
        (n, 60.0)
    } else if let Some(n) = v.strip_suffix('s') {
        (n, 1.0)
    } else {
        (v, 1.0)
    };
    num.trim().parse::<f64>().unwrap() * scale
}

#[test]
fn unit_runs_the_daemon_as_a_dialout_user_and_restarts_it() {
    let u = unit();
    // Exactly the live daemon with the system config: nothing that flies (`--fly`) or denies GNSS.
    assert_eq!(
        one(&u, "Service", "ExecStart"),
        "/usr/bin/quadposnet run --config /etc/quadposnet/config.toml"
    );
    assert_eq!(one(&u, "Service", "User"), "quadposnet");
    assert!(words(&u, "Service", "SupplementaryGroups").contains(&"dialout".to_string()));
    assert_eq!(one(&u, "Service", "Restart"), "on-failure");
    // a configuration the daemon cannot run with exits 78 (EX_CONFIG): systemd stops retrying
    assert_eq!(one(&u, "Service", "RestartPreventExitStatus"), "78");
    let rs = span_s(one(&u, "Service", "RestartSec"));
    // a hung daemon is restarted: it notifies readiness and feeds a watchdog (io::sdnotify)
    assert_eq!(one(&u, "Service", "Type"), "notify");
    assert_eq!(one(&u, "Service", "NotifyAccess"), "main");
    let wd = span_s(one(&u, "Service", "WatchdogSec"));
    // detected and restarted within ArduPilot's ~7 s EKF failsafe; above the idle tick spacing
    assert!((1.0..=5.0).contains(&wd), "WatchdogSec {wd} s");
    assert!(wd + rs <= 6.0, "WatchdogSec {wd} s + RestartSec {rs} s");
    // Fast enough to come back before ArduPilot's ~7 s EKF failsafe, slow enough not to spin.
    assert!((0.5..=3.0).contains(&rs), "RestartSec {rs} s");
    // Enough start attempts that a crash loop in flight keeps being restarted for a while.
    let burst: u32 = one(&u, "Unit", "StartLimitBurst").parse().unwrap();
    let interval = span_s(one(&u, "Unit", "StartLimitIntervalSec"));
    assert!(
        f64::from(burst) * rs >= interval * 0.5,
        "start limit too tight"
    );
    assert!(words(&u, "Unit", "After").contains(&"network.target".to_string()));
    assert_eq!(one(&u, "Install", "WantedBy"), "multi-user.target");
    // journald.
    assert_eq!(one(&u, "Service", "StandardError"), "journal");
    assert!(u["Service"]["Environment"]
        .iter()
        .any(|e| e == "NO_COLOR=1"));
}

#[test]
fn unit_hardening_keeps_the_serial_port_reachable() {
    let u = unit();
    let s = &u["Service"];
    for (k, v) in [
        ("ProtectSystem", "strict"),
        ("NoNewPrivileges", "yes"),
        ("PrivateTmp", "yes"),
        ("ProtectHome", "yes"),
        ("StateDirectory", "quadposnet"),
    ] {
        assert_eq!(one(&u, "Service", k), v, "{k}");
    }
    // These hide or block /dev/ttyAMA0, /dev/ttyACM0 (see the comments in the unit).
    assert!(
        !s.contains_key("PrivateDevices"),
        "PrivateDevices hides the tty"
    );
    assert!(
        !s.contains_key("ProtectClock"),
        "ProtectClock implies DeviceAllow=char-rtc (systemd <= 252 then blocks ttys)"
    );
    assert!(!s.contains_key("DeviceAllow") && !s.contains_key("DevicePolicy"));
    assert!(!s.contains_key("PrivateNetwork") && !s.contains_key("IPAddressDeny"));
    assert!(
        !s.contains_key("PrivateUsers"),
        "PrivateUsers unmaps group dialout"
    );
    // The capability bounding set is empty: serial access needs no capability.
    assert_eq!(one(&u, "Service", "CapabilityBoundingSet"), "");
    // UDP/TCP links need these families.
    let fam = words(&u, "Service", "RestrictAddressFamilies");
    for f in ["AF_INET", "AF_INET6", "AF_UNIX"] {
        assert!(fam.contains(&f.to_string()), "{f}");
    }
}

#[test]
fn pi_config_is_valid_and_does_nothing_on_its_own() {
    let path = repo().join("packaging/config.pi.toml");
    let cfg = Config::from_file(&path).expect("packaging/config.pi.toml must validate");
    assert_eq!(cfg.link.address, "serial:/dev/ttyAMA0:921600");
    // The service never flies on its own: the trajectory generator stays disabled (it also needs
    // command 31011 or `run --fly`, armed, GUIDED/OFFBOARD).
    assert!(
        !cfg.trajectory.enabled,
        "[trajectory] enabled must stay false"
    );
    // No scheduled denial: a field trial is started explicitly (flag or GCS command 31010).
    assert_eq!(cfg.gnss.deny_after_s, 0.0);
    assert_eq!(cfg.gnss.deny_until_s, 0.0);
    // Tlogs land in the unit's StateDirectory (the only writable path under ProtectSystem).
    let u = unit();
    let state = Path::new("/var/lib").join(one(&u, "Service", "StateDirectory"));
    assert!(cfg.record.enabled);
    assert!(
        cfg.record.dir.starts_with(&state),
        "record.dir {:?} outside {state:?}",
        cfg.record.dir
    );
    assert_eq!(
        cfg.model.path,
        Path::new("/usr/share/quadposnet/models/default.onnx")
    );
}

/// Every ```toml block in the guides is a valid (partial) configuration with real key names.
#[test]
fn toml_snippets_in_the_guides_validate() {
    let mut checked = 0;
    let docs = repo().join("docs");
    let Ok(dir) = std::fs::read_dir(&docs) else {
        return;
    };
    let mut files: Vec<_> = dir
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "md"))
        .collect();
    files.sort();
    for f in files {
        let text = std::fs::read_to_string(&f).unwrap();
        let mut block: Option<(usize, String)> = None;
        for (i, line) in text.lines().enumerate() {
            match &mut block {
                None if line.trim_start().starts_with("```toml") => {
                    block = Some((i + 1, String::new()))
                }
                Some((start, body)) if line.trim_start().starts_with("```") => {
                    let origin = PathBuf::from(format!("{}:{start}", f.display()));
                    if let Err(e) = Config::from_toml(body, &origin) {
                        panic!("TOML snippet does not validate: {e}");
                    }
                    checked += 1;
                    block = None;
                }
                Some((_, body)) => {
                    body.push_str(line);
                    body.push('\n');
                }
                None => {}
            }
        }
        assert!(
            block.is_none(),
            "{}: unterminated ```toml block",
            f.display()
        );
    }
    eprintln!("{checked} TOML snippets validated");
}

fn install(root: &Path, extra: &[&str]) -> std::process::Output {
    let out = Command::new("bash")
        .arg(repo().join("scripts/install-pi.sh"))
        .arg("--prefix")
        .arg(root)
        .args(["--bin", env!("CARGO_BIN_EXE_quadposnet")])
        .args(extra)
        .env_remove("DESTDIR")
        .output()
        .expect("run bash");
    assert!(
        out.status.success(),
        "install-pi.sh {extra:?} failed:\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Every file under `root` with its mode and size (symlinks with their target).
fn tree(root: &Path) -> Vec<String> {
    fn walk(root: &Path, dir: &Path, out: &mut Vec<String>) {
        use std::os::unix::fs::PermissionsExt;
        let mut entries: Vec<_> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap())
            .collect();
        entries.sort_by_key(|e| e.file_name());
        for e in entries {
            let p = e.path();
            let rel = p.strip_prefix(root).unwrap().display().to_string();
            let md = std::fs::symlink_metadata(&p).unwrap();
            if md.file_type().is_symlink() {
                out.push(format!(
                    "{rel} -> {}",
                    std::fs::read_link(&p).unwrap().display()
                ));
            } else if md.is_dir() {
                out.push(format!("{rel}/ {:o}", md.permissions().mode() & 0o7777));
                walk(root, &p, out);
            } else {
                out.push(format!(
                    "{rel} {:o} {}",
                    md.permissions().mode() & 0o7777,
                    md.len()
                ));
            }
        }
    }
    let mut out = Vec::new();
    walk(root, root, &mut out);
    out
}

fn mode(p: &Path) -> u32 {
    use std::os::unix::fs::PermissionsExt;
    std::fs::metadata(p).unwrap().permissions().mode() & 0o7777
}

#[cfg(unix)]
#[test]
fn install_script_stages_a_complete_tree_and_uninstalls() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path();
    install(root, &["--no-start"]);

    let bin = root.join("usr/bin/quadposnet");
    assert_eq!(mode(&bin), 0o755);
    assert_eq!(
        std::fs::read(&bin).unwrap(),
        std::fs::read(env!("CARGO_BIN_EXE_quadposnet")).unwrap()
    );
    let unit = root.join("etc/systemd/system/quadposnet.service");
    assert_eq!(mode(&unit), 0o644);
    assert_eq!(
        std::fs::read(&unit).unwrap(),
        std::fs::read(repo().join("packaging/quadposnet.service")).unwrap()
    );
    let cfg_path = root.join("etc/quadposnet/config.toml");
    assert_eq!(mode(&cfg_path), 0o640);
    Config::from_file(&cfg_path).expect("installed config validates");
    assert!(root.join("usr/share/doc/quadposnet/default.toml").is_file());
    assert!(root.join("var/lib/quadposnet/tlogs").is_dir());
    assert_eq!(mode(&root.join("var/lib/quadposnet")), 0o750);

    // Models: every committed one, and default.onnx pointing at one of them; without models
    // the installed config must not name a file that does not exist.
    let committed: Vec<_> = std::fs::read_dir(repo().join("models"))
        .map(|d| {
            d.filter_map(Result::ok)
                .filter(|e| e.path().extension().is_some_and(|x| x == "onnx"))
                .collect()
        })
        .unwrap_or_default();
    let models = root.join("usr/share/quadposnet/models");
    let installed = Config::from_file(&cfg_path).unwrap();
    if committed.is_empty() {
        assert_eq!(installed.model.path, PathBuf::new());
        assert!(!models.join("default.onnx").exists());
    } else {
        for m in &committed {
            assert!(models.join(m.file_name()).is_file(), "{:?}", m.file_name());
        }
        assert!(
            models.join("default.onnx").is_file(),
            "default.onnx resolves"
        );
        // chosen by metadata (#16 item 2): the ArduPilot RAW_IMU model, never a Crazyflie one
        let target = std::fs::read_link(models.join("default.onnx")).unwrap();
        let want = std::fs::read_to_string(repo().join("models/DEFAULT")).unwrap();
        assert_eq!(target, PathBuf::from(format!("{}.onnx", want.trim())));
        let side = std::fs::read_to_string(models.join("default.toml")).unwrap();
        assert!(
            side.contains("imu = \"RAW_IMU\"") && side.contains("dataset = \"tlog\""),
            "default.toml: {side}"
        );
        assert_eq!(
            installed.model.path,
            Path::new("/usr/share/quadposnet/models/default.onnx")
        );
        // the installed `demo`, run away from the source tree, finds the installed models
        let away = tempfile::tempdir().unwrap();
        let out = std::process::Command::new(&bin)
            .current_dir(away.path())
            .args(["demo", "--fast", "--out", "demo-out"])
            .env_remove("QUADPOSNET_CONFIG")
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success(), "{out:?}");
        let used = models.join("d3-sh-s2.onnx");
        assert!(
            stdout.contains(&format!("model file: {}", used.display())),
            "the installed demo did not use {}: {stdout}",
            used.display()
        );
    }

    // Idempotent: a second run leaves the same tree.
    let first = tree(root);
    install(root, &["--no-start"]);
    assert_eq!(first, tree(root), "second install changed the tree");

    // The operator's config is never overwritten; the shipped one lands beside it.
    let mine = "[link]\naddress = \"udpin:127.0.0.1:14550\"\n";
    std::fs::write(&cfg_path, mine).unwrap();
    install(root, &["--no-start"]);
    assert_eq!(std::fs::read_to_string(&cfg_path).unwrap(), mine);
    assert!(root.join("etc/quadposnet/config.toml.new").is_file());

    // Uninstall keeps config and tlogs; purge removes them.
    std::fs::write(root.join("var/lib/quadposnet/tlogs/flight.tlog"), b"x").unwrap();
    install(root, &["--uninstall"]);
    assert!(!bin.exists() && !unit.exists());
    assert!(!root.join("usr/share/quadposnet").exists());
    assert!(!root.join("usr/share/doc/quadposnet").exists());
    assert_eq!(std::fs::read_to_string(&cfg_path).unwrap(), mine);
    assert!(root.join("var/lib/quadposnet/tlogs/flight.tlog").is_file());
    install(root, &["--uninstall", "--purge"]);
    assert!(!root.join("etc/quadposnet").exists());
    assert!(!root.join("var/lib/quadposnet").exists());
}

#[test]
fn unit_parser_handles_repeats_and_empty_values() {
    let u = parse_unit("[Service]\n# c\nA=1 2\nA=3\nB=\n");
    assert_eq!(words(&u, "Service", "A"), ["1", "2", "3"]);
    assert_eq!(one(&u, "Service", "B"), "");
    assert_eq!(span_s("500ms"), 0.5);
    assert_eq!(span_s("1min"), 60.0);
}

/// `--version` names the commit and features; a bad configuration exits 78 (what the unit's
/// `RestartPreventExitStatus` stops on), a bad option value 64, and both name what is wrong.
#[test]
fn version_and_exit_codes_a_service_manager_can_use() {
    let bin = env!("CARGO_BIN_EXE_quadposnet");
    let v = std::process::Command::new(bin)
        .arg("--version")
        .output()
        .unwrap();
    let v = String::from_utf8_lossy(&v.stdout);
    assert!(v.contains("(git ") && v.contains("features: "), "{v}");
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("bad.toml");
    std::fs::write(&cfg, "[mavlink]\nsystem_id = 0\n").unwrap();
    let out = std::process::Command::new(bin)
        .args(["--config"])
        .arg(&cfg)
        .args(["run", "--no-record"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(78), "{out:?}");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("mavlink.system_id") && err.contains("bad.toml"),
        "{err}"
    );
    let key = dir.path().join("key");
    std::fs::write(&key, "pass\n").unwrap();
    std::fs::write(
        &cfg,
        format!("[mavlink]\nsigning_key_file = \"{}\"\n", key.display()),
    )
    .unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o644)).unwrap();
    let out = std::process::Command::new(bin)
        .args(["--config"])
        .arg(&cfg)
        .args(["run", "--no-record", "--link", "udpin:127.0.0.1:0"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(78), "{out:?}");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("mode 644") && err.contains("chmod 600"),
        "{err}"
    );
}
