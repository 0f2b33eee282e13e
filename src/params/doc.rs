//! The README's parameter reference, generated from the commented parameter
//! files themselves (the comment block above each key is its documentation),
//! so it cannot drift from what is shipped: a test compares the two.

/// Markdown table of every key in a TOML file written in the house style:
/// `[section]` headers, a `# comment` block directly above each `key =
/// value`, an optional `# range` comment after the value. An array that
/// spans lines (`key = [` … `]`) is one key, shown as `[…]`: its rows are
/// the file's to read.
pub fn reference(toml_text: &str) -> String {
    let mut out = String::from("| key | default | meaning |\n|---|---|---|\n");
    let mut section = String::new();
    let mut comment: Vec<String> = Vec::new();
    let mut in_array = false;
    for raw in toml_text.lines() {
        let line = raw.trim();
        if in_array {
            in_array = !line.starts_with(']');
            continue;
        }
        if line.is_empty() {
            comment.clear();
        } else if let Some(c) = line.strip_prefix('#') {
            comment.push(c.trim().to_string());
        } else if line.starts_with('[') {
            section = line.trim_matches(|c| c == '[' || c == ']').to_string();
            comment.clear();
        } else if let Some((key, rest)) = line.split_once('=') {
            let (mut value, trailing) = match rest.split_once(" #") {
                Some((v, t)) => (v.trim(), Some(t.trim())),
                None => (rest.trim(), None),
            };
            if value == "[" {
                in_array = true;
                value = "[…]";
            }
            let mut meaning = comment.join(" ");
            if let Some(t) = trailing {
                if !meaning.is_empty() {
                    meaning.push(' ');
                }
                meaning.push_str(t);
            }
            let key = if section.is_empty() {
                key.trim().to_string()
            } else {
                format!("{section}.{}", key.trim())
            };
            out.push_str(&format!(
                "| `{key}` | `{}` | {} |\n",
                value.replace('|', "\\|"),
                meaning.replace('|', "\\|")
            ));
            comment.clear();
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_take_the_comment_above_and_the_range_beside() {
        let t = "# Top.\nname = \"x\"\n\n[link]\n# How often.\n# Twice.\nrate_hz = 2.0  # 1–10\nbare = 1\n";
        let r = reference(t);
        assert!(r.contains("| `name` | `\"x\"` | Top. |"), "{r}");
        assert!(
            r.contains("| `link.rate_hz` | `2.0` | How often. Twice. 1–10 |"),
            "{r}"
        );
        assert!(r.contains("| `link.bare` | `1` |  |"), "{r}");
    }

    #[test]
    fn an_array_over_several_lines_is_one_key() {
        let t = "[m]\n# Rows.\nrpm = [\n  [1, 2],  # a\n  [3, 4],\n]\n# After.\nnext = 2\n";
        let r = reference(t);
        assert!(r.contains("| `m.rpm` | `[…]` | Rows. |"), "{r}");
        assert!(r.contains("| `m.next` | `2` | After. |"), "{r}");
        assert_eq!(r.lines().count(), 4, "{r}");
    }
}
