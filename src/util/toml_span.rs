//! Finding where a configuration key sits in the TOML text, so that a value
//! that parses but is out of range is still reported as `FILE:LINE:COL`.

use toml_edit::{ImDocument, Item};

/// 1-based line and column of byte offset `pos` in `text`.
pub fn line_col(text: &str, pos: usize) -> (usize, usize) {
    let pos = pos.min(text.len());
    let before = &text[..pos];
    let line = before.matches('\n').count() + 1;
    let col = before.rfind('\n').map_or(pos, |nl| pos - nl - 1) + 1;
    (line, col)
}

/// Byte offset of the key at a dotted path (`transfer.lambda`,
/// `selector.gpio.1.line`: numbers index arrays), or of the nearest
/// enclosing key that exists; 0 when nothing matches.
pub fn span_of(text: &str, path: &str) -> usize {
    let Ok(doc) = ImDocument::parse(text) else {
        return 0;
    };
    let parts: Vec<&str> = path.split('.').filter(|p| !p.is_empty()).collect();
    let mut best = 0usize;
    walk_item(doc.as_item(), &parts, &mut best);
    best
}

fn walk_table(t: &dyn toml_edit::TableLike, parts: &[&str], best: &mut usize) {
    let Some((first, rest)) = parts.split_first() else {
        return;
    };
    if let Some((k, v)) = t.get_key_value(first) {
        if let Some(s) = k.span() {
            *best = s.start;
        }
        walk_item(v, rest, best);
    }
}

fn walk_item(item: &Item, parts: &[&str], best: &mut usize) {
    let Some((first, rest)) = parts.split_first() else {
        return;
    };
    match item {
        Item::Table(t) => walk_table(t, parts, best),
        Item::ArrayOfTables(a) => {
            if let Some(t) = first.parse::<usize>().ok().and_then(|i| a.get(i)) {
                if let Some(s) = t.span() {
                    *best = s.start;
                }
                walk_table(t, rest, best);
            }
        }
        Item::Value(v) => {
            if let Some(t) = v.as_inline_table() {
                walk_table(t, parts, best);
            } else if let Some(s) = v
                .as_array()
                .zip(first.parse::<usize>().ok())
                .and_then(|(a, i)| a.get(i))
                .and_then(|e| e.span())
            {
                *best = s.start;
            }
        }
        Item::None => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_nested_keys_and_array_entries() {
        let text = "[a]\nx = 1\n\n[b.c]\ny = 2\n\n[[d]]\nz = 1\n[[d]]\nz = 5\n";
        assert_eq!(line_col(text, span_of(text, "a.x")), (2, 1));
        assert_eq!(line_col(text, span_of(text, "b.c.y")), (5, 1));
        assert_eq!(line_col(text, span_of(text, "d.1.z")), (10, 1));
        // Missing leaf: the nearest enclosing key.
        assert_eq!(line_col(text, span_of(text, "a.nope")), (1, 2));
        assert_eq!(line_col("ab\ncd", 4), (2, 2));
    }
}
