//! What the message tests share: hex, and the checked-in test vectors (`name hex` per line,
//! `#` comments).

pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// The (name, hex) lines of a test-vector file.
pub fn vectors(text: &str) -> Vec<(&str, &str)> {
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| l.split_once(' ').expect("name hex"))
        .collect()
}
