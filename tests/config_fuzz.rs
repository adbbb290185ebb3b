//! Property tests of sweep-file parsing and validation: arbitrary input never panics,
//! and every rejection of a well-formed file names the offending key and its line.

use std::path::Path;

use gchain::config;
use gchain::experiment::sweep::Sweep;
use proptest::prelude::*;

const SECTIONS: [&str; 6] = ["sweep", "chain", "measure", "integrator", "run", "bogus"];
const KEYS: [&str; 20] = [
    "impurity_depth",
    "probe_distance",
    "impulse",
    "impurity_mass",
    "impurity_count",
    "exponent",
    "zip",
    "eta",
    "gravity",
    "grain_mass",
    "grains",
    "t_end",
    "separation",
    "noise",
    "sample_dt",
    "method",
    "dt",
    "precision",
    "backend",
    "wheels",
];

fn value() -> impl Strategy<Value = String> {
    prop_oneof![
        (-1e3f64..1e3).prop_map(|x| format!("{x}")),
        (-5i64..3000).prop_map(|x| x.to_string()),
        Just("\"twin\"".to_string()),
        Just("\"rk4\"".to_string()),
        Just("\"nonsense\"".to_string()),
        Just("[]".to_string()),
        prop::collection::vec(-10.0f64..2000.0, 1..4).prop_map(|v| format!("{v:?}")),
        (0.0f64..500.0, 0.0f64..2000.0, -5.0f64..200.0)
            .prop_map(|(a, b, c)| format!("{{ start = {a}, stop = {b}, step = {c} }}")),
        (0.0f64..5.0, 0.0f64..50.0, 0usize..30, any::<bool>())
            .prop_map(|(a, b, n, l)| format!("{{ start = {a}, stop = {b}, points = {n}, log = {l} }}")),
        Just("[[\"impulse\", \"impurity_depth\"]]".to_string()),
        Just("true".to_string()),
    ]
}

fn document() -> impl Strategy<Value = String> {
    prop::collection::vec((0..SECTIONS.len(), prop::collection::vec((0..KEYS.len(), value()), 0..4)), 0..4)
        .prop_map(|sections| {
            let mut seen = std::collections::HashSet::new();
            let mut text = String::from("# generated\n");
            for (s, entries) in sections {
                if !seen.insert(s) {
                    continue;
                }
                text.push_str(&format!("[{}]\n", SECTIONS[s]));
                let mut keys = std::collections::HashSet::new();
                for (k, v) in entries {
                    if keys.insert(k) {
                        text.push_str(&format!("{} = {v}\n", KEYS[k]));
                    }
                }
            }
            text
        })
}

fn check(text: &str) -> Result<(), TestCaseError> {
    let path = Path::new("fuzz.toml");
    let outcome = config::parse(path, text).and_then(|f| config::apply(&f, path, text, Sweep::default()));
    if let Err(e) = outcome {
        let msg = e.to_string();
        // Syntax errors name the file and line; semantic ones the key as well.
        prop_assert!(msg.contains("fuzz.toml:"), "no file and line in {msg:?}");
        let named = KEYS.iter().chain(SECTIONS.iter()).any(|k| msg.contains(k)) || msg.contains("config");
        prop_assert!(named, "no key in {msg:?}");
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_text_never_panics(text in ".{0,200}") {
        let _ = config::parse(Path::new("fuzz.toml"), &text)
            .and_then(|f| config::apply(&f, Path::new("fuzz.toml"), &text, Sweep::default()));
    }

    #[test]
    fn generated_sweep_files_are_accepted_or_rejected_by_name(text in document()) {
        check(&text)?;
        // What is accepted must also size into runnable setups or fail with a named parameter.
        let path = Path::new("fuzz.toml");
        if let Ok((sweep, _)) = config::parse(path, &text).and_then(|f| config::apply(&f, path, &text, Sweep::default())) {
            if let Err(e) = sweep.setups() {
                prop_assert!(e.to_string().starts_with("invalid "), "{e}");
            }
        }
    }
}
