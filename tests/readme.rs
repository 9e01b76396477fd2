//! The README's examples and `riskplan --help`'s, run as written: every
//! `$ riskplan ...` line of the README's `console` blocks that needs no
//! vehicle (no `--link`), and every example of the top-level help, in a
//! scratch copy of the bundled maps. A command must succeed (or exit as
//! its `; echo $?` line says) and print what the README shows: line by
//! line, timings aside, `...` standing for any text.

use crate::util::root;
use std::path::Path;
use std::process::Command;

/// One example: the command line after `riskplan`, and the output shown.
struct Example {
    args: Vec<String>,
    shown: Vec<String>,
    exit: i32,
}

/// Splits a shell line into words (single and double quotes, no escapes).
fn words(line: &str) -> Vec<String> {
    let (mut out, mut cur, mut quote, mut any) = (Vec::new(), String::new(), None, false);
    for ch in line.chars() {
        match (quote, ch) {
            (None, '\'' | '"') => (quote, any) = (Some(ch), true),
            (Some(q), c) if c == q => quote = None,
            (None, c) if c.is_whitespace() => {
                if any {
                    out.push(std::mem::take(&mut cur));
                }
                any = false;
            }
            (_, c) => {
                cur.push(c);
                any = true;
            }
        }
    }
    if any {
        out.push(cur);
    }
    out
}

/// The README's runnable examples.
fn readme_examples(text: &str) -> Vec<Example> {
    let (mut out, mut in_block) = (Vec::<Example>::new(), false);
    for line in text.lines() {
        if line.starts_with("```") {
            in_block = line == "```console";
            // Output shown in a new block belongs to no earlier command.
            out.push(Example { args: Vec::new(), shown: Vec::new(), exit: 0 });
            continue;
        }
        if !in_block {
            continue;
        }
        if let Some(cmd) = line.strip_prefix("$ riskplan ") {
            let (cmd, exit) = match cmd.strip_suffix("; echo $?") {
                Some(c) => (c, None),
                None => (cmd, Some(0)),
            };
            out.push(Example { args: words(cmd), shown: Vec::new(), exit: exit.unwrap_or(-1) });
        } else if line.starts_with("$ ") {
            out.push(Example { args: Vec::new(), shown: Vec::new(), exit: 0 }); // another program: not run
        } else if let Some(e) = out.last_mut() {
            e.shown.push(line.to_string());
        }
    }
    out.retain(|e| !e.args.is_empty());
    for e in &mut out {
        while e.shown.last().is_some_and(|l| l.trim().is_empty()) {
            e.shown.pop();
        }
        if e.exit == -1 {
            // The last line shown is the exit code.
            e.exit = e.shown.pop().and_then(|c| c.trim().parse().ok()).expect("`; echo $?` shows the code");
        }
    }
    out.retain(|e| !e.args.is_empty() && !e.args.iter().any(|a| a == "--link" || a == "..."));
    out
}

/// `text` with every timing (a number before ` ms`, or a `*_ms` JSON value) as `<t>`.
fn untimed(text: &str) -> String {
    let mut out = String::new();
    let chars: Vec<char> = text.chars().collect();
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        let number_start = c.is_ascii_digit() && (i == 0 || !chars[i - 1].is_ascii_alphanumeric());
        if number_start {
            let mut j = i;
            while j < chars.len()
                && (chars[j].is_ascii_digit() || chars[j] == '.' || chars[j] == 'e' || chars[j] == '-')
            {
                j += 1;
            }
            let after: String = chars[j..chars.len().min(j + 3)].iter().collect();
            let before: String = chars[i.saturating_sub(5)..i].iter().collect();
            if after == " ms" || before.ends_with("_ms\":") {
                out.push_str("<t>");
                i = j;
                continue;
            }
        }
        out.push(c);
        i += 1;
    }
    out
}

/// Whether `line` is what `shown` shows, `...` standing for any text.
fn looks_like(shown: &str, line: &str) -> bool {
    let (shown, line) = (untimed(shown), untimed(line));
    let parts: Vec<&str> = shown.split("...").collect();
    if parts.len() == 1 {
        return shown == line;
    }
    let (first, last) = (parts[0], parts[parts.len() - 1]);
    let Some(mut rest) = line.strip_prefix(first) else { return false };
    for p in &parts[1..parts.len() - 1] {
        match rest.find(p) {
            Some(at) => rest = &rest[at + p.len()..],
            None => return false,
        }
    }
    rest.ends_with(last)
}

/// A scratch directory with the bundled maps and fixtures copied (examples
/// write there) and the models and runtime linked.
fn scratch() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let copy = |from: &Path, to: &Path| {
        let ok = Command::new("cp").arg("-R").arg(from).arg(to).status().unwrap().success();
        assert!(ok, "cp {}", from.display());
    };
    copy(&root().join("maps"), dir.path());
    std::fs::create_dir_all(dir.path().join("tests")).unwrap();
    copy(&root().join("tests/fixtures"), &dir.path().join("tests"));
    for linked in ["models", ".venv"] {
        std::os::unix::fs::symlink(root().join(linked), dir.path().join(linked)).unwrap();
    }
    dir
}

fn run(dir: &Path, args: &[String]) -> (i32, Vec<String>) {
    let out = Command::new(env!("CARGO_BIN_EXE_riskplan")).args(args).current_dir(dir).output().unwrap();
    let mut text = String::from_utf8_lossy(&out.stdout).into_owned();
    text.push_str(&String::from_utf8_lossy(&out.stderr));
    (out.status.code().unwrap_or(-1), text.lines().map(String::from).collect())
}

#[test]
fn every_readme_example_runs_as_written_and_prints_what_it_shows() {
    let text = std::fs::read_to_string(root().join("README.md")).unwrap();
    let examples = readme_examples(&text);
    assert!(examples.len() >= 8, "the README's examples were found: {}", examples.len());
    let dir = scratch();
    let mut wrong = Vec::new();
    for e in &examples {
        let (code, lines) = run(dir.path(), &e.args);
        let cmd = format!("riskplan {}", e.args.join(" "));
        if code != e.exit {
            wrong.push(format!("{cmd}: exit {code}, the README says {}\n  {}", e.exit, lines.join("\n  ")));
            continue;
        }
        if !e.shown.is_empty()
            && (lines.len() != e.shown.len() || !e.shown.iter().zip(&lines).all(|(s, l)| looks_like(s, l)))
        {
            wrong.push(format!(
                "{cmd}: prints\n  {}\nthe README shows\n  {}",
                lines.join("\n  "),
                e.shown.join("\n  ")
            ));
        }
    }
    assert!(wrong.is_empty(), "README examples that no longer hold:\n{}", wrong.join("\n\n"));
}

#[test]
fn every_example_of_the_help_runs() {
    let dir = scratch();
    let (code, help) = run(dir.path(), &["--help".to_string()]);
    assert_eq!(code, 0);
    let examples: Vec<Vec<String>> =
        help.iter().filter_map(|l| l.trim().strip_prefix("riskplan ")).map(words).filter(|w| !w.is_empty()).collect();
    assert!(examples.len() >= 3, "{help:?}");
    for args in examples {
        let (code, lines) = run(dir.path(), &args);
        assert_eq!(code, 0, "riskplan {}:\n{}", args.join(" "), lines.join("\n"));
    }
}

#[test]
fn the_matcher_ignores_timings_and_honours_ellipses() {
    assert!(looks_like("search: 0.080 ms (heuristic 0.013 ms)", "search: 0.056 ms (heuristic 0.018 ms)"));
    assert!(!looks_like("route: 21 moves", "route: 22 moves"));
    assert!(looks_like(
        r#"{"path":[[2,15],...,[11,7]],"search_ms":0.07}"#,
        r#"{"path":[[2,15],[2,14],[11,7]],"search_ms":0.05}"#
    ));
    assert!(!looks_like("a...c", "abd"));
    assert_eq!(
        words("eval --maps 'maps/random32/*.json' --tasks 3"),
        ["eval", "--maps", "maps/random32/*.json", "--tasks", "3"]
    );
}
