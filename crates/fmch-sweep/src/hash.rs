//! A stable 64-bit hash (FNV-1a) of a spec's canonical form.
//!
//! The hash identifies a sweep's content: comments, key order and
//! whitespace do not change it; any value does. It is written to every part
//! file and manifest and compared when a run resumes.

/// FNV-1a, 64 bit (offset basis 0xcbf29ce484222325, prime 0x100000001b3).
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// The hash as 16 lower-case hex digits.
pub fn hex(h: u64) -> String {
    format!("{h:016x}")
}

/// A canonical text of a TOML value: tables with sorted keys, floats in
/// Rust's shortest round-trip form, strings JSON-escaped.
pub fn canonical(v: &toml::Value) -> String {
    let mut s = String::new();
    write_canonical(v, &mut s);
    s
}

fn write_canonical(v: &toml::Value, out: &mut String) {
    use toml::Value;
    match v {
        Value::String(s) => {
            out.push('"');
            for ch in s.chars() {
                match ch {
                    '"' => out.push_str("\\\""),
                    '\\' => out.push_str("\\\\"),
                    c if (c as u32) < 0x20 => out.push_str(&format!("\\u{:04x}", c as u32)),
                    c => out.push(c),
                }
            }
            out.push('"');
        }
        Value::Integer(i) => out.push_str(&i.to_string()),
        Value::Float(f) => out.push_str(&format!("{f:?}")),
        Value::Boolean(b) => out.push_str(if *b { "true" } else { "false" }),
        Value::Datetime(d) => {
            out.push_str("@\"");
            out.push_str(&d.to_string());
            out.push('"');
        }
        Value::Array(a) => {
            out.push('[');
            for (i, x) in a.iter().enumerate() {
                if i > 0 {
                    out.push(',');
                }
                write_canonical(x, out);
            }
            out.push(']');
        }
        Value::Table(t) => {
            let mut keys: Vec<&String> = t.keys().collect();
            keys.sort();
            out.push('{');
            for (i, k) in keys.iter().enumerate() {
                if i > 0 {
                    out.push(',');
                }
                write_canonical(&Value::String((*k).clone()), out);
                out.push(':');
                write_canonical(&t[k.as_str()], out);
            }
            out.push('}');
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fnv1a_reference_values() {
        // Reference values of FNV-1a 64 from the FNV authors' test suite
        // (http://www.isthe.com/chongo/src/fnv/test_fnv.c).
        assert_eq!(fnv1a64(b""), 0xcbf29ce484222325);
        assert_eq!(fnv1a64(b"a"), 0xaf63dc4c8601ec8c);
        assert_eq!(fnv1a64(b"foobar"), 0x85944171f73967e8);
    }

    #[test]
    fn canonical_ignores_comments_order_and_layout() {
        let a: toml::Value = toml::from_str("b = 1.5 # c\na = [1, 2]\n[t]\nx = 'q'").unwrap();
        let b: toml::Value = toml::from_str("[t]\nx = \"q\"\n")
            .map(|mut v: toml::Value| {
                let t = v.as_table_mut().unwrap();
                t.insert("a".into(), toml::Value::Array(vec![1.into(), 2.into()]));
                t.insert("b".into(), toml::Value::Float(1.5));
                v
            })
            .unwrap();
        assert_eq!(canonical(&a), canonical(&b));
        assert_eq!(canonical(&a), r#"{"a":[1,2],"b":1.5,"t":{"x":"q"}}"#);
    }
}
