//! Every `quadposnet …` command line in the README and the docs parses with the current CLI
//! (#16 item 8), and the documents agree with the binary where they quote it: the parameter
//! table with the parameters the daemon serves, the QGroundControl actions file with the
//! commands it obeys.
//!
//! Command lines are taken from fenced code blocks (```), joined across `\` continuations,
//! cut at a pipe, redirection or `&&`, stripped of a trailing `# comment`, of `sudo [-u USER]`
//! and of environment assignments. A line whose program is `quadposnet` (or a path ending in
//! `/quadposnet`, or `cargo run … --`) is parsed by clap exactly as the binary parses it.
//! Placeholders (`...`, `…`) are dropped. Without the `train` feature a `train` line parses as
//! the feature-less stub; check.sh also runs this test with `--features train`, where the real
//! `train` arguments are checked.

use clap::Parser;
use quadposnet::cli::Cli;
use std::path::{Path, PathBuf};

fn docs() -> Vec<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files = vec![root.join("README.md"), root.join("models/README.md")];
    for dir in ["docs", "data/demo", "data/sitl-corpus"] {
        let mut md: Vec<PathBuf> = std::fs::read_dir(root.join(dir))
            .unwrap()
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "md"))
            .collect();
        md.sort();
        files.extend(md);
    }
    files
}

/// Split a shell line into words: whitespace separates, quotes group, `\x` escapes.
fn words(line: &str) -> Vec<String> {
    let (mut out, mut cur, mut quote, mut any) = (Vec::new(), String::new(), None, false);
    let mut chars = line.chars();
    while let Some(c) = chars.next() {
        match (quote, c) {
            (None, '\'' | '"') => {
                quote = Some(c);
                any = true;
            }
            (Some(q), c) if c == q => quote = None,
            (None, '\\') | (Some('"'), '\\') => {
                if let Some(n) = chars.next() {
                    cur.push(n);
                }
            }
            (None, c) if c.is_whitespace() => {
                if any || !cur.is_empty() {
                    out.push(std::mem::take(&mut cur));
                }
                any = false;
            }
            (_, c) => cur.push(c),
        }
    }
    if any || !cur.is_empty() {
        out.push(cur);
    }
    out
}

/// The argv of a `quadposnet` invocation on this shell line, if it is one.
fn invocation(line: &str) -> Option<Vec<String>> {
    // a comment after whitespace ends the command
    let line = match line.find(" #") {
        Some(i) => &line[..i],
        None => line,
    };
    let mut w = words(line);
    // cut at the first pipe, redirection or command separator
    if let Some(i) = w.iter().position(|t| {
        matches!(
            t.as_str(),
            "|" | "||" | "&&" | ";" | ">" | ">>" | "2>" | "2>&1" | "<" | "&"
        )
    }) {
        w.truncate(i);
    }
    let mut i = 0;
    while i < w.len() {
        let t = w[i].as_str();
        if is_env_assignment(t) {
            i += 1;
        } else if t == "sudo" {
            i += 1;
            if w.get(i).map(String::as_str) == Some("-u") {
                i += 2;
            }
        } else if t == "cargo" && w.get(i + 1).map(String::as_str) == Some("run") {
            // an example or another binary is not the CLI
            if w[i..].iter().any(|t| t == "--example" || t == "--bin") {
                return None;
            }
            let dd = w[i..].iter().position(|t| t == "--")?;
            let mut argv = vec!["quadposnet".to_string()];
            argv.extend(w[i + dd + 1..].iter().cloned());
            return Some(clean(argv));
        } else {
            break;
        }
    }
    let prog = w.get(i)?;
    if prog == "quadposnet" || prog.ends_with("/quadposnet") {
        let mut argv = vec!["quadposnet".to_string()];
        argv.extend(w[i + 1..].iter().cloned());
        return Some(clean(argv));
    }
    None
}

/// `NAME=value` before the program (an environment variable for it).
fn is_env_assignment(t: &str) -> bool {
    t.split_once('=').is_some_and(|(name, _)| {
        !name.is_empty()
            && name
                .chars()
                .all(|c| c.is_ascii_uppercase() || c.is_ascii_digit() || c == '_')
    })
}

fn clean(argv: Vec<String>) -> Vec<String> {
    argv.into_iter()
        .filter(|a| !matches!(a.as_str(), "..." | "…" | ""))
        .collect()
}

/// (file, line number, argv) of every invocation in a fenced code block.
fn command_lines() -> Vec<(String, usize, Vec<String>)> {
    let mut found = Vec::new();
    for f in docs() {
        let text = std::fs::read_to_string(&f).unwrap();
        let name = f
            .strip_prefix(env!("CARGO_MANIFEST_DIR"))
            .unwrap_or(&f)
            .display()
            .to_string();
        let (mut in_fence, mut joined, mut start) = (false, String::new(), 0);
        for (n, line) in text.lines().enumerate() {
            if line.trim_start().starts_with("```") {
                in_fence = !in_fence;
                joined.clear();
                continue;
            }
            if !in_fence {
                continue;
            }
            if joined.is_empty() {
                start = n + 1;
            }
            let l = line.trim_end();
            if let Some(head) = l.strip_suffix('\\') {
                joined.push_str(head);
                joined.push(' ');
                continue;
            }
            joined.push_str(l);
            let trimmed = joined.trim_start().trim_start_matches("$ ").to_string();
            if let Some(argv) = invocation(&trimmed) {
                found.push((name.clone(), start, argv));
            }
            joined.clear();
        }
    }
    found
}

#[test]
fn the_shell_word_splitter_handles_quotes_and_comments() {
    assert_eq!(words(r#"a "b c" 'd' e\ f"#), vec!["a", "b c", "d", "e f"]);
    assert_eq!(
        invocation("sudo -u quadposnet quadposnet run --config /etc/x.toml  # as the service"),
        Some(vec![
            "quadposnet".into(),
            "run".into(),
            "--config".into(),
            "/etc/x.toml".into()
        ])
    );
    assert_eq!(
        invocation("RUST_LOG=debug target/release/quadposnet demo --fast | tee x"),
        Some(vec!["quadposnet".into(), "demo".into(), "--fast".into()])
    );
    assert_eq!(
        invocation("cargo run --release -- replay a.tlog"),
        Some(vec!["quadposnet".into(), "replay".into(), "a.tlog".into()])
    );
    assert_eq!(invocation("journalctl -u quadposnet -f"), None);
}

#[test]
fn every_documented_command_line_parses() {
    let lines = command_lines();
    assert!(lines.len() > 40, "found only {} command lines", lines.len());
    let mut bad = Vec::new();
    for (file, line, argv) in &lines {
        if let Err(e) = Cli::try_parse_from(argv) {
            if matches!(
                e.kind(),
                clap::error::ErrorKind::DisplayHelp | clap::error::ErrorKind::DisplayVersion
            ) {
                continue;
            }
            let first = e.to_string().lines().next().unwrap_or("").to_string();
            bad.push(format!("{file}:{line}: `{}`: {first}", argv.join(" ")));
        }
    }
    assert!(
        bad.is_empty(),
        "{} stale command lines:\n{}",
        bad.len(),
        bad.join("\n")
    );
}

#[test]
fn the_parameter_table_lists_exactly_the_parameters_served() {
    use quadposnet::engine::params::PARAMS;
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let doc = std::fs::read_to_string(root.join("docs/field-trial.md")).unwrap();
    let documented: Vec<&str> = doc
        .lines()
        .filter_map(|l| l.strip_prefix("| `QPN_"))
        .filter_map(|l| l.split('`').next())
        .filter(|n| !["DRT", "SIG", "RES", "BIAS", "OFS"].contains(n))
        .collect();
    let served: Vec<String> = PARAMS.iter().map(|p| p.name[4..].to_string()).collect();
    assert_eq!(documented, served, "docs/field-trial.md parameter table");
}

#[test]
fn the_qgc_actions_file_sends_our_commands_to_our_component() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text =
        std::fs::read_to_string(root.join("packaging/ground-station/qgc-mavlink-actions.json"))
            .unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(v["fileType"], "MavlinkActions");
    assert_eq!(v["version"], 1);
    let actions = v["actions"].as_array().unwrap();
    let mut cmds: Vec<(u64, f64)> = actions
        .iter()
        .map(|a| {
            assert_eq!(a["compId"], 197, "{a}");
            assert!(
                a["label"].is_string() && a["description"].is_string(),
                "{a}"
            );
            (a["mavCmd"].as_u64().unwrap(), a["param1"].as_f64().unwrap())
        })
        .collect();
    cmds.sort_by(|a, b| a.partial_cmp(b).unwrap());
    use quadposnet::engine::{CMD_APPROVE_SWITCH_BACK, CMD_DENY_GNSS, CMD_TRAJECTORY};
    let want: Vec<(u64, f64)> = [CMD_DENY_GNSS, CMD_TRAJECTORY, CMD_APPROVE_SWITCH_BACK]
        .iter()
        .flat_map(|c| [(*c as u64, 0.0), (*c as u64, 1.0)])
        .collect();
    assert_eq!(cmds, want);
}

/// Repository paths a document cites (in `code` or a link target), without placeholders.
fn cited_paths(text: &str) -> Vec<String> {
    const ROOTS: [&str; 13] = [
        "crates/",
        "src/",
        "scripts/",
        "tests/",
        "docs/",
        "models/",
        "packaging/",
        "config/",
        "data/",
        "examples/",
        "fuzz/",
        "benches/",
        ".ci/",
    ];
    let mut out = Vec::new();
    let mut push = |raw: &str| {
        let p = raw
            .trim_start_matches("./")
            .trim_start_matches("../")
            .split(['#', ' ', ':', ')', ','])
            .next()
            .unwrap_or("")
            .trim_end_matches(['.', '/']);
        // `fuzz/corpus/TARGET`, `out/NNNN`: an upper-case segment stands for a name
        let upper_segment = p
            .split('/')
            .any(|seg| seg.len() >= 3 && seg.chars().all(|c| c.is_ascii_uppercase() || c == '_'));
        let placeholder = p.contains(['*', '<', '>', '{', '$', '…', '?', '['])
            || upper_segment
            || p.contains("NNN")
            || p.contains("...");
        if ROOTS.iter().any(|r| p.starts_with(r)) && !placeholder {
            out.push(p.to_string());
        }
    };
    for (i, chunk) in text.split('`').enumerate() {
        if i % 2 == 1 {
            for w in chunk.split_whitespace() {
                push(w);
            }
        }
    }
    for part in text.split("](").skip(1) {
        push(part);
    }
    out
}

#[test]
fn every_repository_file_a_document_cites_exists() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut missing = Vec::new();
    for f in docs() {
        let text = std::fs::read_to_string(&f).unwrap();
        let dir = f.parent().unwrap();
        for p in cited_paths(&text) {
            // files the reader makes by following the document
            const READERS_OWN: [&str; 2] = ["models/myquad-mh-s0.onnx", "models/mine.onnx"];
            // relative to the repository root, or to the document (links)
            if !root.join(&p).exists()
                && !dir.join(&p).exists()
                && !READERS_OWN.contains(&p.as_str())
            {
                missing.push(format!("{}: {p}", f.strip_prefix(root).unwrap().display()));
            }
        }
    }
    missing.sort();
    missing.dedup();
    assert!(
        missing.is_empty(),
        "{} cited files not in the repository:\n{}",
        missing.len(),
        missing.join("\n")
    );
}
