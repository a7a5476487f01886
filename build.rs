//! Build script: stamps the binary with the git commit and enabled features (`--version`, and the
//! `git_commit` of a model's sidecar).

fn main() {
    let commit = std::env::var("QUADPOSNET_GIT_COMMIT").ok().or_else(|| {
        std::process::Command::new("git")
            .args(["rev-parse", "--short=12", "HEAD"])
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    });
    let dirty = std::process::Command::new("git")
        .args(["status", "--porcelain", "--untracked-files=no"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .is_some_and(|o| !o.stdout.is_empty());
    let commit = match commit {
        Some(c) if dirty => format!("{c}-dirty"),
        Some(c) => c,
        None => "unknown".into(),
    };
    // the optional features, comma-separated (`features: rerun` is how scripts/sitl/closed_loop.py
    // knows `replay --rerun` works)
    let on: Vec<&str> = [
        ("CARGO_FEATURE_TRAIN", "train"),
        ("CARGO_FEATURE_RERUN", "rerun"),
    ]
    .into_iter()
    .filter(|(var, _)| std::env::var_os(var).is_some())
    .map(|(_, name)| name)
    .collect();
    let features = if on.is_empty() {
        "none".to_string()
    } else {
        on.join(",")
    };
    println!("cargo:rustc-env=QUADPOSNET_GIT_COMMIT={commit}");
    println!(
        "cargo:rustc-env=QUADPOSNET_LONG_VERSION={} (git {commit}, features: {features})",
        std::env::var("CARGO_PKG_VERSION").unwrap_or_default()
    );
    println!("cargo:rerun-if-env-changed=QUADPOSNET_GIT_COMMIT");
    // re-stamp when HEAD, the index or a branch moves. Git says where they are: in a worktree
    // `.git` is a file, and HEAD and the index live in the worktree's own git directory, the
    // branches in the common one (watching `.git/HEAD` there watched nothing: a stale stamp)
    let git_path = |what: &str| {
        std::process::Command::new("git")
            .args(["rev-parse", what])
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| std::path::PathBuf::from(String::from_utf8_lossy(&o.stdout).trim()))
    };
    let dir = git_path("--git-dir").unwrap_or_else(|| ".git".into());
    let common = git_path("--git-common-dir").unwrap_or_else(|| dir.clone());
    for p in [
        dir.join("HEAD"),
        dir.join("index"),
        common.join("refs/heads"),
        common.join("packed-refs"),
    ] {
        if p.exists() {
            println!("cargo:rerun-if-changed={}", p.display());
        }
    }
}
