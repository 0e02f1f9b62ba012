//! Bad scene values never panic: every numeric field of the default scene, set in turn to
//! negative, zero, huge and tiny values, gives either a clear error naming a field or a
//! scene that `check` and the testbed's constructor handle without panicking.

use std::path::Path;

use sim::Scene;

fn numeric_paths(v: &serde_json::Value, path: &mut Vec<String>, out: &mut Vec<Vec<String>>) {
    match v {
        serde_json::Value::Number(_) => out.push(path.clone()),
        serde_json::Value::Object(m) => {
            for (k, x) in m {
                path.push(k.clone());
                numeric_paths(x, path, out);
                path.pop();
            }
        }
        serde_json::Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                path.push(i.to_string());
                numeric_paths(x, path, out);
                path.pop();
            }
        }
        _ => {}
    }
}

fn set(v: &mut serde_json::Value, path: &[String], x: serde_json::Value) {
    let mut cur = v;
    for p in path {
        cur = match p.parse::<usize>() {
            Ok(i) if cur.is_array() => &mut cur[i],
            _ => &mut cur[p.as_str()],
        };
    }
    *cur = x;
}

#[test]
fn every_numeric_field_mutated_never_panics() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let text = std::fs::read_to_string(root.join("scenes/z-motion.json")).expect("scene");
    let base: serde_json::Value = serde_json::from_str(&text).expect("JSON");
    let mut paths = Vec::new();
    numeric_paths(&base, &mut Vec::new(), &mut paths);
    assert!(paths.len() > 50, "{} numeric fields", paths.len());
    let (mut refused, mut accepted) = (0, 0);
    for path in &paths {
        for x in [
            serde_json::json!(-1.0),
            serde_json::json!(0),
            serde_json::json!(1e9),
            serde_json::json!(1e-9),
        ] {
            let mut v = base.clone();
            set(&mut v, path, x.clone());
            let text = serde_json::to_string(&v).expect("JSON");
            let outcome =
                std::panic::catch_unwind(|| match Scene::parse(&text, Path::new("m.json")) {
                    Err(e) => {
                        let msg = e.to_string();
                        assert!(msg.contains("m.json"), "{msg}");
                        false
                    }
                    Ok(scene) => match sim::check::check(&scene) {
                        Err(_) => false,
                        Ok(_) => scene.testbed().is_ok(),
                    },
                });
            match outcome {
                Ok(true) => accepted += 1,
                Ok(false) => refused += 1,
                Err(_) => panic!("{} = {x} panicked", path.join(".")),
            }
        }
    }
    eprintln!(
        "{} mutations: {refused} refused with an error, {accepted} accepted",
        4 * paths.len()
    );
    assert!(refused > 0 && accepted > 0);
}
