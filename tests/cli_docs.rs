//! docs/cli.md says what `--help` says: every flag its synopsis gives a subcommand is one that
//! subcommand takes.

use std::path::Path;
use std::process::Command;

fn help(words: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_zoo")).args(words).arg("--help").output().unwrap();
    assert!(out.status.success(), "zoo {} --help failed", words.join(" "));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn every_flag_in_the_cli_synopsis_is_in_its_subcommands_help() {
    let doc = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/cli.md")).unwrap();
    let synopsis = doc.split("```").nth(1).expect("docs/cli.md opens with a synopsis block");
    // A line starting `zoo X` names subcommand X (and for bench, buffer, env and demos convert, its
    // own subcommand); indented lines continue it.
    let mut checked = 0;
    // The subcommands a synopsis line is about: `zoo bench env|trpo [...]` is about both.
    let mut commands: Vec<Vec<String>> = Vec::new();
    for line in synopsis.lines() {
        let words: Vec<&str> = line.split_whitespace().collect();
        if words.first() == Some(&"zoo") {
            let second = words.get(2).copied().unwrap_or("");
            commands = if matches!(words[1], "bench" | "env" | "buffer") || (words[1] == "demos" && second == "convert")
            {
                second.split('|').map(|sub| vec![words[1].to_string(), sub.to_string()]).collect()
            } else {
                vec![vec![words[1].to_string()]]
            };
        }
        for command in &commands {
            let words_ref: Vec<&str> = command.iter().map(String::as_str).collect();
            let text = help(&words_ref);
            for flag in line.split(|c: char| !(c.is_ascii_alphanumeric() || c == '-')).filter(|w| w.starts_with("--")) {
                assert!(
                    text.contains(&format!("{flag} ")) || text.contains(&format!("{flag}\n")),
                    "docs/cli.md gives `zoo {}` the flag {flag}, which its --help does not list:\n{text}",
                    command.join(" ")
                );
                checked += 1;
            }
        }
    }
    assert!(checked > 60, "only {checked} flags checked: the synopsis was not read");
}
