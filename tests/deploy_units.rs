//! The systemd units of deploy/systemd: every `ExecStart` is a catchds command line the
//! binary accepts once the unit's variables are expanded, with the defaults of the unit and
//! with those of `catchds.env`; the files it names exist; every variable it uses has a
//! default; and `systemd-analyze verify` finds nothing to say about the units (where
//! systemd-analyze is installed).

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::collections::BTreeMap;
use std::path::PathBuf;

const INSTALLED_BIN: &str = "/opt/catchds/target/release/catchds";

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn units() -> Vec<(String, String)> {
    let mut out: Vec<(String, String)> = std::fs::read_dir(repo().join("deploy/systemd"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "service"))
        .map(|p| {
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            (name, std::fs::read_to_string(&p).unwrap())
        })
        .collect();
    out.sort();
    out
}

/// `KEY=value` pairs: the unit's `Environment=` lines, or the lines of an environment file.
fn assignments<'a>(lines: impl Iterator<Item = &'a str>) -> BTreeMap<String, String> {
    lines
        .filter_map(|l| l.split_once('='))
        .map(|(k, v)| (k.trim().to_string(), v.trim().to_string()))
        .collect()
}

/// `${VAR}` replaced from `env`; panics naming a variable without a value.
fn expand(line: &str, env: &BTreeMap<String, String>, unit: &str) -> String {
    let mut out = String::new();
    let mut rest = line;
    while let Some(i) = rest.find("${") {
        out.push_str(&rest[..i]);
        let end = rest[i..]
            .find('}')
            .unwrap_or_else(|| panic!("{unit}: unclosed ${{ in {line}"));
        let var = &rest[i + 2..i + end];
        let value = env
            .get(var)
            .unwrap_or_else(|| panic!("{unit}: ${{{var}}} has no Environment= default"));
        out.push_str(value);
        rest = &rest[i + end + 1..];
    }
    out.push_str(rest);
    out
}

#[test]
fn every_unit_runs_a_command_line_the_binary_accepts() {
    let file_env = assignments(
        std::fs::read_to_string(repo().join("deploy/systemd/catchds.env"))
            .unwrap()
            .lines()
            .filter(|l| !l.trim_start().starts_with('#')),
    );
    let all = units();
    assert!(
        all.len() >= 4,
        "expected the router, physics, controller and gym units: {all:?}"
    );
    for (name, text) in &all {
        let unit_env = assignments(text.lines().filter_map(|l| l.strip_prefix("Environment=")));
        let exec = text
            .lines()
            .find_map(|l| l.strip_prefix("ExecStart="))
            .unwrap_or_else(|| panic!("{name}: no ExecStart"));
        let mut with_file = unit_env.clone();
        with_file.extend(file_env.clone());
        for env in [&unit_env, &with_file] {
            let line = expand(exec, env, name);
            let words: Vec<&str> = line.split_whitespace().collect();
            assert_eq!(
                words[0], INSTALLED_BIN,
                "{name}: the binary is not the documented one"
            );
            for pair in words.windows(2) {
                if pair[0].ends_with("config") {
                    assert!(
                        repo().join(pair[1]).is_file(),
                        "{name}: {} names a missing file {}",
                        pair[0],
                        pair[1]
                    );
                }
            }
            // clap rejects an unknown flag or a bad enum value before it prints the help.
            let out = common::catchds()
                .args(&words[1..])
                .arg("--help")
                .output()
                .unwrap();
            assert!(
                out.status.success(),
                "{name}: `{line}` is refused: {}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
    }
}

#[test]
fn systemd_analyze_finds_nothing_to_say_about_the_units() {
    let Ok(probe) = std::process::Command::new("systemd-analyze")
        .arg("--version")
        .output()
    else {
        eprintln!("systemd-analyze is not installed: the units were checked by the other test only");
        return;
    };
    assert!(probe.status.success());
    let dir = common::scratch("units");
    let bin = env!("CARGO_BIN_EXE_catchds");
    let repo = repo();
    for (name, text) in units() {
        // Installed in /opt/catchds as the user catchds; here the build and the checkout.
        let local = text.replace(INSTALLED_BIN, bin).replace(
            "WorkingDirectory=/opt/catchds",
            &format!("WorkingDirectory={}", repo.display()),
        );
        std::fs::write(dir.join(&name), local).unwrap();
    }
    let files: Vec<PathBuf> = units().into_iter().map(|(n, _)| dir.join(n)).collect();
    let out = std::process::Command::new("systemd-analyze")
        .args(["verify", "--man=no"])
        .args(&files)
        .current_dir(&dir)
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success() && said.trim().is_empty(),
        "systemd-analyze verify: {said}"
    );
}
