//! What a newcomer meets first, held to what the README says: the quick start prints exactly
//! the output the README shows, `--help` names every protocol `--protocol` takes, and every
//! example arm the repository ships runs as shipped.

use std::process::Command;

use canjoint_protocol::ProtocolChoice;

const README: &str = include_str!("../../../README.md");

/// The quick start's command line (after `--`) and the output block that follows it.
fn quick_start() -> (Vec<&'static str>, &'static str) {
    let section = README
        .split("## Quick start")
        .nth(1)
        .expect("the README has a quick start");
    let command = section
        .lines()
        .find(|l| l.starts_with("cargo run ") && l.contains(" -- "))
        .expect("a cargo run command in the quick start");
    let args = command
        .split_once(" -- ")
        .map(|(_, args)| args.split_whitespace().collect())
        .unwrap();
    let printed = section
        .split_once("It prints:\n\n```\n")
        .and_then(|(_, rest)| rest.split_once("```\n"))
        .map(|(block, _)| block)
        .expect("the output block after `It prints:`");
    (args, printed)
}

#[test]
fn the_quick_start_prints_what_the_readme_shows() {
    let (args, printed) = quick_start();
    let out = Command::new(env!("CARGO_BIN_EXE_gateway"))
        .args(&args)
        .output()
        .expect("gateway runs");
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(
        String::from_utf8_lossy(&out.stdout),
        printed,
        "`gateway {}` no longer prints what the README's quick start shows",
        args.join(" ")
    );
}

#[test]
fn help_names_every_protocol() {
    let out = Command::new(env!("CARGO_BIN_EXE_gateway"))
        .arg("--help")
        .output()
        .expect("gateway runs");
    let help = String::from_utf8_lossy(&out.stdout);
    for name in ProtocolChoice::names() {
        assert!(
            help.contains(name),
            "`gateway --help` does not name --protocol {name}:\n{help}"
        );
        assert!(
            name.parse::<ProtocolChoice>().is_ok(),
            "{name} is listed but not taken"
        );
    }
}

#[test]
fn every_shipped_arm_runs_as_shipped() {
    let arms = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../arms");
    let mut files: Vec<_> = std::fs::read_dir(&arms)
        .expect("gateway/arms")
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    assert!(files.len() >= 3, "{files:?}");
    for file in files {
        let out = Command::new(env!("CARGO_BIN_EXE_gateway"))
            .arg("--arm")
            .arg(&file)
            .args(["step", "--velocity", "0.1", "--duration", "0.5", "--quiet"])
            .output()
            .expect("gateway runs");
        assert!(
            out.status.success(),
            "{} does not run as shipped: {}",
            file.display(),
            String::from_utf8_lossy(&out.stderr)
        );
    }
}
