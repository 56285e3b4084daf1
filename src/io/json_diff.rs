//! The differences between two JSON values, by dotted path: how a refusal names the config
//! fields or inputs in which two runs differ.

use serde_json::Value;

/// The fields in which `old` and `new` differ, as `path: old → new` (dotted paths; arrays
/// of objects of the same length compared element by element), leaving out the top-level
/// keys in `ignored`.
pub(crate) fn differences(old: &Value, new: &Value, ignored: &[&str]) -> Vec<String> {
    let without = |v: &Value| {
        let mut v = v.clone();
        if let Some(o) = v.as_object_mut() {
            for key in ignored {
                o.remove(*key);
            }
        }
        v
    };
    let mut out = Vec::new();
    diff("", &without(old), &without(new), &mut out);
    out
}

/// At most ten differences, then how many there are.
pub(crate) fn shorten(d: &[String]) -> String {
    match d.len() {
        0..=10 => d.join("; "),
        n => format!("{}; … ({n} in all)", d[..10].join("; ")),
    }
}

/// A value as JSON, or for a long one its kind and size (a list of 75K cut-outs).
fn brief(v: &Value) -> String {
    let text = v.to_string();
    match v {
        _ if text.chars().count() <= 120 => text,
        Value::Array(a) => format!("[{} items]", a.len()),
        Value::Object(o) => format!("{{{} fields}}", o.len()),
        _ => format!("{}…", text.chars().take(117).collect::<String>()),
    }
}

fn diff(at: &str, a: &Value, b: &Value, out: &mut Vec<String>) {
    let join = |k: &str| if at.is_empty() { k.to_string() } else { format!("{at}.{k}") };
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
            keys.sort();
            keys.dedup();
            for k in keys {
                diff(&join(k), x.get(k).unwrap_or(&Value::Null), y.get(k).unwrap_or(&Value::Null), out);
            }
        }
        (Value::Array(x), Value::Array(y)) if x.len() == y.len() && x.iter().all(|v| v.is_object()) => {
            for (i, (p, q)) in x.iter().zip(y).enumerate() {
                diff(&format!("{at}[{i}]"), p, q, out);
            }
        }
        _ if a != b => out.push(format!("{at}: {} → {}", brief(a), brief(b))),
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn differences_name_the_fields_and_leave_out_the_ignored() {
        let a =
            json!({"seed": 1, "out": "x", "sequences": {"frames": 24, "objects": [1, 3]}, "meshes": [{"path": "a.obj", "weight": 1.0}]});
        let b =
            json!({"seed": 2, "out": "y", "sequences": {"frames": 24, "objects": [2, 3]}, "meshes": [{"path": "b.obj", "weight": 1.0}]});
        let d = differences(&a, &b, &["out"]);
        assert_eq!(d, ["meshes[0].path: \"a.obj\" → \"b.obj\"", "seed: 1 → 2", "sequences.objects: [1,3] → [2,3]"]);
        assert!(differences(&a, &a, &[]).is_empty());
        assert_eq!(differences(&a, &b, &[]).len(), 4);
        let many: Vec<String> = (0..12).map(|i| i.to_string()).collect();
        assert!(shorten(&many).ends_with("(12 in all)"));
        assert!(brief(&json!(vec![0; 100])).contains("100 items"));
    }
}
