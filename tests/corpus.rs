//! The bad-input corpus (`tests/corpus.toml`): maps, fences, flags, plan
//! files, configurations, goals, tlogs and key files, each with the exit
//! code and the words its message must contain, run by one table-driven
//! test against the real binary. A PX4 mock autopilot holds a mission
//! throughout; after every case that names the link, what it stores must be
//! unchanged (unless the case is a valid upload).

use crate::util::sitl::Sitl;
use crate::util::{riskplan, root};
use serde::Deserialize;
use serde_json::Value;
use std::collections::BTreeMap;

#[derive(Deserialize)]
struct Case {
    name: String,
    args: Vec<String>,
    exit: i32,
    words: Vec<String>,
    #[serde(default)]
    files: BTreeMap<String, String>,
    #[serde(default)]
    hex: BTreeMap<String, String>,
}

#[derive(Deserialize)]
struct Corpus {
    case: Vec<Case>,
}

fn unhex(s: &str) -> Vec<u8> {
    (0..s.len()).step_by(2).map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap()).collect()
}

/// The lists the mock holds.
fn lists(v: &Value) -> [Value; 3] {
    [v["mission"].clone(), v["fence"].clone(), v["rally"].clone()]
}

#[test]
fn every_bad_input_is_refused_with_its_code_and_words_and_nothing_reaches_the_vehicle() {
    let text = std::fs::read_to_string(root().join("tests/corpus.toml")).unwrap();
    let corpus: Corpus = toml::from_str(&text).unwrap();
    assert!(corpus.case.len() >= 80, "the corpus has {} cases", corpus.case.len());
    let mock = Sitl::mock(&["--home", "32.7129047,-117.1605667,20"]);
    let demo = root().join("maps/city/demo.json").display().to_string();
    let held = riskplan(&["upload", "--link", &mock.link, "--map", &demo, "--from", "2,15", "--to", "11,7"]);
    assert!(held.status.success(), "{}", String::from_utf8_lossy(&held.stderr));
    let mut before = lists(&mock.stored());
    assert!(before[0].as_array().is_some_and(|m| !m.is_empty()));
    let mut failures = Vec::new();
    for c in &corpus.case {
        let dir = tempfile::tempdir().unwrap();
        let subst = |s: &str| {
            s.replace("{tmp}", dir.path().to_str().unwrap())
                .replace("{root}", root().to_str().unwrap())
                .replace("{demo}", &demo)
                .replace("{small}", root().join("tests/fixtures/small.json").to_str().unwrap())
                .replace("{link}", &mock.link)
        };
        for (name, body) in &c.files {
            std::fs::write(dir.path().join(name), subst(body)).unwrap();
        }
        for (name, bytes) in &c.hex {
            std::fs::write(dir.path().join(name), unhex(bytes)).unwrap();
        }
        let args: Vec<String> = c.args.iter().map(|a| subst(a)).collect();
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let out = riskplan(&args);
        let (code, err) = (out.status.code().unwrap_or(-1), String::from_utf8_lossy(&out.stderr));
        if err.contains("panicked") {
            failures.push(format!("{}: PANIC: {err}", c.name));
        }
        if code != c.exit {
            failures.push(format!("{}: exit {code}, expected {}: {err}", c.name, c.exit));
        }
        for w in &c.words {
            let said = format!("{err}{}", String::from_utf8_lossy(&out.stdout));
            if !said.contains(w.as_str()) {
                failures.push(format!("{}: the message lacks `{w}`: {said}", c.name));
            }
        }
        if c.args.iter().any(|a| a.contains("{link}")) {
            let after = lists(&mock.stored());
            if c.exit == 0 {
                before = after;
            } else if after != before {
                failures.push(format!("{}: the vehicle's lists changed", c.name));
            }
        }
    }
    assert!(failures.is_empty(), "{} of {} cases failed:\n{}", failures.len(), corpus.case.len(), failures.join("\n"));
}
