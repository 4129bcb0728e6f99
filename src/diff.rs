//! The first place two documents differ, for refusals that name the field
//! (a resume or merge over rows made by another experiment, a cached row made
//! with another solver setting).

use serde::Serialize;
use serde_json::Value;

/// The dotted path (`grid.fields.sea.depth`, `solver.backend.bnb.levels`,
/// `seeds[2]`) of the first value, in key order, that differs between `a`
/// and `b`, with both values as short JSON; `None` when they are equal.
pub fn first_difference<T: Serialize>(a: &T, b: &T) -> Option<Difference> {
    let (Ok(a), Ok(b)) = (serde_json::to_value(a), serde_json::to_value(b)) else {
        return Some(Difference {
            path: String::new(),
            here: "?".into(),
            there: "?".into(),
        });
    };
    first_value_difference(&a, &b, String::new())
}

/// Where two documents differ and the two values there.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Difference {
    /// The dotted path, empty for the documents themselves.
    pub path: String,
    /// The first document's value there (JSON, cut to 60 characters).
    pub here: String,
    /// The second document's.
    pub there: String,
}

impl std::fmt::Display for Difference {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let path = if self.path.is_empty() {
            "(the whole document)"
        } else {
            &self.path
        };
        write!(f, "`{path}` ({} here, {} there)", self.here, self.there)
    }
}

fn short(v: Option<&Value>) -> String {
    let text = v.map_or_else(|| "absent".to_string(), Value::to_string);
    if text.chars().count() > 60 {
        let cut: String = text.chars().take(57).collect();
        format!("{cut}…")
    } else {
        text
    }
}

/// [`first_difference`] of two JSON values under the path `at`.
pub fn first_value_difference(a: &Value, b: &Value, at: String) -> Option<Difference> {
    let join = |k: &str| {
        if at.is_empty() {
            k.to_string()
        } else {
            format!("{at}.{k}")
        }
    };
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
            keys.sort();
            keys.dedup();
            keys.into_iter().find_map(|k| match (x.get(k), y.get(k)) {
                (Some(p), Some(q)) => first_value_difference(p, q, join(k)),
                (p, q) => Some(Difference {
                    path: join(k),
                    here: short(p),
                    there: short(q),
                }),
            })
        }
        (Value::Array(x), Value::Array(y)) if x.len() == y.len() => x
            .iter()
            .zip(y)
            .enumerate()
            .find_map(|(i, (p, q))| first_value_difference(p, q, format!("{at}[{i}]"))),
        _ => (a != b).then(|| Difference {
            path: at,
            here: short(Some(a)),
            there: short(Some(b)),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn the_first_differing_path_is_named_with_both_values() {
        let a = json!({"grid": {"castaways": [3, 5], "name": "x"}, "seeds": 10});
        let b = json!({"grid": {"castaways": [3, 6], "name": "x"}, "seeds": 10});
        let d = first_difference(&a, &b).unwrap();
        assert_eq!(d.path, "grid.castaways[1]");
        assert_eq!((d.here.as_str(), d.there.as_str()), ("5", "6"));
        assert_eq!(first_difference(&a, &a), None);
        let c = json!({"grid": {"castaways": [3, 5]}, "seeds": 10});
        assert_eq!(first_difference(&a, &c).unwrap().path, "grid.name");
    }
}
