//! YAML settings layered on one another: a config file on the one it `extends:`, a preset under
//! the keys a file sets (perception and policy configs alike).

use serde_yaml::Value;

/// `over`'s keys on top of `base`'s: mappings merge key by key, anything else replaces, and a
/// mapping naming another `backend:` than the base's replaces it whole (its keys are the new
/// backend's, and the old one's would be unknown to it).
pub fn overlay(base: &mut Value, over: Value) {
    match (base, over) {
        (Value::Mapping(b), Value::Mapping(o))
            if b.get("backend")
                .is_none_or(|k| o.get("backend").is_none_or(|n| n == k)) =>
        {
            for (k, v) in o {
                match b.get_mut(&k) {
                    Some(slot) => overlay(slot, v),
                    None => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (b, o) => *b = o,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn yaml(text: &str) -> Value {
        serde_yaml::from_str(text).unwrap()
    }

    #[test]
    fn mappings_merge_and_another_backend_replaces() {
        let mut base =
            yaml("a: { b: 1, c: [1, 2] }\ns: { backend: graph, k: 3 }\nt: { backend: x, k: 1 }");
        overlay(
            &mut base,
            yaml("a: { c: [3], d: 4 }\ns: { backend: sim_sam, m: 5 }\nt: { k: 2 }"),
        );
        assert_eq!(
            base,
            yaml(
                "a: { b: 1, c: [3], d: 4 }\ns: { backend: sim_sam, m: 5 }\nt: { backend: x, k: 2 }"
            )
        );
    }
}
